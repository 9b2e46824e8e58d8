// The page's elements by id, and its one status line.
export const $ = <T extends HTMLElement>(id: string) => document.getElementById(id) as T;

export function showStatus(text: string): void {
  $<HTMLSpanElement>("status").textContent = text;
}
