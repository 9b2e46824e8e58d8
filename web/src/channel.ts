// The live channel (/ws/viewer): binary protobuf both ways, re-subscribed
// after every reconnect, so a server restart costs the viewer a snapshot.
import { create, fromBinary, toBinary } from "@bufbuild/protobuf";
import { SubscribeSchema, ViewerMessageSchema, ViewerRequestSchema, type ViewerMessage } from "./gen/sonomap/v1/viewer_pb.js";
import { Backoff } from "./reconnect.js";

export type ChannelState = "connecting" | "live" | "offline";

export interface Subscription {
  site: string;
  engine: string;
  layer: string;
}

export class LiveChannel {
  private ws: WebSocket | null = null;
  private wanted: Subscription | null = null;
  private urlSite: string | null = null; // the site in the open connection's URL
  private readonly backoff = new Backoff();
  private timer: number | undefined;
  private stopped = false;

  constructor(
    private readonly url: string,
    private readonly onMessage: (m: ViewerMessage) => void,
    private readonly onState: (s: ChannelState, detail: string) => void,
  ) {}

  start(): void {
    this.stopped = false;
    this.connect();
  }

  stop(): void {
    this.stopped = true;
    window.clearTimeout(this.timer);
    this.ws?.close();
    this.ws = null;
  }

  subscribe(s: Subscription): void {
    this.wanted = s;
    // The URL names the site (?site=): a proxy in front of several servers
    // routes the channel by it (deploy/shards/), so another site is another
    // connection, perhaps to another server.
    if (this.ws && this.urlSite !== s.site) {
      const old = this.ws;
      this.ws = null;
      old.close();
      window.clearTimeout(this.timer);
      if (!this.stopped) this.connect();
      return;
    }
    this.send();
  }

  private send(): void {
    if (!this.wanted || !this.ws || this.ws.readyState !== WebSocket.OPEN) return;
    const request = create(ViewerRequestSchema, {
      kind: { case: "subscribe", value: create(SubscribeSchema, this.wanted) },
    });
    this.ws.send(toBinary(ViewerRequestSchema, request));
  }

  private connect(): void {
    this.onState("connecting", "connecting…");
    this.urlSite = this.wanted?.site ?? null;
    const ws = new WebSocket(this.urlSite !== null ? `${this.url}?site=${encodeURIComponent(this.urlSite)}` : this.url);
    ws.binaryType = "arraybuffer";
    this.ws = ws;
    ws.onopen = () => {
      performance.mark("sonomap-ws-open");
      this.onState("live", "live");
      this.send();
    };
    ws.onmessage = (event) => {
      this.backoff.reset();
      performance.mark("sonomap-message");
      let message: ViewerMessage;
      try {
        message = fromBinary(ViewerMessageSchema, new Uint8Array(event.data as ArrayBuffer));
      } catch (e) {
        this.onState("offline", `a message did not decode: ${String(e)}`);
        ws.close();
        return;
      }
      performance.mark("sonomap-decoded");
      this.onMessage(message);
    };
    ws.onclose = (event) => {
      if (this.ws !== ws) return;
      this.ws = null;
      if (this.stopped) return;
      const delay = this.backoff.next();
      const why = event.reason ? `closed: ${event.reason}` : "disconnected";
      this.onState("offline", `${why}; reconnecting in ${(delay / 1000).toFixed(1)} s`);
      this.timer = window.setTimeout(() => this.connect(), delay);
    };
  }
}
