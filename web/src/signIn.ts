// Sign-in: the dialog that takes a token when the server asks for one
// (POST /api/v1/login sets the cookie), and the check, when the live
// channel drops, that the page is still signed in.
import { api, HttpError } from "./api.js";
import { $ } from "./dom.js";

const dialog = $<HTMLDialogElement>("signin");

// `signedIn` runs once a token is accepted; `beforeAsking` stops what a
// signed-out page must not keep trying (the live channel).
export function setUpSignIn(beforeAsking: () => void, signedIn: () => Promise<void>): { ask: () => void; check: () => Promise<void> } {
  const ask = () => {
    beforeAsking();
    if (!dialog.open) dialog.showModal();
  };
  $("signin-form").addEventListener("submit", async (event) => {
    event.preventDefault();
    const token = $<HTMLInputElement>("token").value.trim();
    try {
      await api.login(token);
      $("signin-error").textContent = "";
      $<HTMLInputElement>("token").value = "";
      dialog.close();
      await signedIn();
    } catch (e) {
      $("signin-error").textContent = e instanceof HttpError ? e.message : String(e);
    }
  });
  const check = async () => {
    try {
      if (!(await api.whoami()).signed_in) ask();
    } catch {
      // the server is away: the channel keeps trying
    }
  };
  $("logout").addEventListener("click", async () => {
    await api.logout();
    location.reload();
  });
  return { ask, check };
}
