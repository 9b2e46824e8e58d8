// When to try again after the live channel drops: quickly at first, then
// backing off to a ceiling, and from the start once a connection held.

export class Backoff {
  private attempt = 0;
  constructor(
    private readonly firstMs = 250,
    private readonly maxMs = 5000,
  ) {}
  // The delay before the next attempt.
  next(): number {
    const ms = Math.min(this.maxMs, this.firstMs * 2 ** this.attempt);
    this.attempt = Math.min(this.attempt + 1, 30);
    return ms;
  }
  // A connection was made and answered: the next drop starts over.
  reset(): void {
    this.attempt = 0;
  }
}
