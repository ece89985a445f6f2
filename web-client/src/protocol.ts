// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The wire format of protocol/PROTOCOL.md: requests out, replies and frames in. No DOM here, so
// Node's test runner covers it.

export const PROTOCOL_VERSION = 1;
export const FRAME_HEADER_BYTES = 64;
const MAGIC = [0x43, 0x41, 0x57, 0x46]; // "CAWF"

export interface FrameHeader {
  version: number;
  still: boolean; // full quality
  applied: boolean; // every command up to lastCommand is applied
  exported: boolean; // an export (`render_still` with a size or format): not the view's frame
  png: boolean; // its payload is a PNG, not a JPEG
  preview: boolean; // a preview of a slow still (the standard preset): the still follows
  refined: boolean; // a progressive still's refinement: the mean of `pass` passes
  pass: number; // the still's passes averaged in this frame (1: the still), 0 for other frames
  frame: number;
  lastCommand: number; // -1: none
  receivedUs: number; // server steady clock
  renderStartUs: number; // the rest: microseconds after receipt
  renderEndUs: number;
  encodeEndUs: number;
  sendUs: number;
  width: number;
  height: number;
  jpegQuality: number;
  resolutionPercent: number;
}

export class ProtocolError extends Error {}

// Reads the 64-byte header of a frame message (little-endian). Throws ProtocolError for a short
// message, a wrong magic or an unknown version.
export function parseFrameHeader(buf: ArrayBuffer): FrameHeader {
  if (buf.byteLength < FRAME_HEADER_BYTES) throw new ProtocolError(`frame of ${buf.byteLength} bytes is shorter than its header`);
  const b = new Uint8Array(buf, 0, FRAME_HEADER_BYTES);
  for (let i = 0; i < 4; ++i) if (b[i] !== MAGIC[i]) throw new ProtocolError("not a Cutaway frame (bad magic)");
  const v = new DataView(buf, 0, FRAME_HEADER_BYTES);
  const version = v.getUint16(4, true);
  if (version !== PROTOCOL_VERSION) throw new ProtocolError(`frame version ${version}, expected ${PROTOCOL_VERSION}`);
  const flags = v.getUint16(6, true);
  return {
    version,
    still: (flags & 1) !== 0,
    applied: (flags & 2) !== 0,
    exported: (flags & 4) !== 0,
    png: (flags & 8) !== 0,
    preview: (flags & 16) !== 0,
    refined: (flags & 32) !== 0,
    pass: v.getUint8(54),
    frame: Number(v.getBigUint64(8, true)),
    lastCommand: Number(v.getBigInt64(16, true)),
    receivedUs: Number(v.getBigUint64(24, true)),
    renderStartUs: v.getUint32(32, true),
    renderEndUs: v.getUint32(36, true),
    encodeEndUs: v.getUint32(40, true),
    sendUs: v.getUint32(44, true),
    width: v.getUint16(48, true),
    height: v.getUint16(50, true),
    jpegQuality: v.getUint8(52),
    resolutionPercent: v.getUint8(53),
  };
}

// The JPEG after the header, as a view (no copy).
export function frameJpeg(buf: ArrayBuffer): Uint8Array {
  return new Uint8Array(buf, FRAME_HEADER_BYTES);
}

export type Json = null | boolean | number | string | Json[] | { [k: string]: Json };
export interface Request {
  id: number;
  type: string;
  [field: string]: Json;
}
export interface Reply {
  type: "ack" | "error" | "event";
  id?: number | null;
  result?: any;
  code?: string;
  field?: string;
  message?: string;
  event?: string;
  body?: any;
}

export class ServerError extends Error {
  constructor(public readonly reply: Reply) {
    super(reply.field ? `${reply.field}: ${reply.message ?? "error"}` : reply.message ?? "error");
  }
}

// Numbers requests and matches replies to them. `send` puts text on the socket.
export class Requests {
  private nextId = 1;
  private pending = new Map<number, { resolve: (r: any) => void; reject: (e: Error) => void; type: string }>();
  readonly sentAt = new Map<number, number>(); // id -> client time (ms), for latency

  constructor(private send: (text: string) => void, private now: () => number = () => performance.now()) {}

  // Sends a request; the promise resolves with the ack's result or rejects with ServerError.
  request(type: string, fields: Record<string, Json> = {}): Promise<any> {
    const id = this.nextId++;
    const msg: Request = { id, type, ...fields };
    return new Promise((resolve, reject) => {
      this.pending.set(id, { resolve, reject, type });
      this.sentAt.set(id, this.now());
      if (this.sentAt.size > 512) this.sentAt.delete(this.sentAt.keys().next().value as number);
      this.send(JSON.stringify(msg));
    });
  }

  // Sends without waiting for the reply (ack_frame, streams of camera moves); errors are logged.
  fire(type: string, fields: Record<string, Json> = {}): number {
    const id = this.nextId;
    this.request(type, fields).catch((e) => console.warn(`${type}: ${e.message}`));
    return id;
  }

  // A text message from the server: settles its request; returns it for events and orphans.
  handle(text: string): Reply {
    const r = JSON.parse(text) as Reply;
    if ((r.type === "ack" || r.type === "error") && typeof r.id === "number") {
      const p = this.pending.get(r.id);
      if (p) {
        this.pending.delete(r.id);
        if (r.type === "ack") p.resolve(r.result ?? {});
        else p.reject(new ServerError(r));
      }
    }
    return r;
  }

  // The connection dropped: every request still waiting fails.
  failAll(why: string): void {
    for (const [, p] of this.pending) p.reject(new Error(why));
    this.pending.clear();
  }

  get waiting(): number {
    return this.pending.size;
  }
}
