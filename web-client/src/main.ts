// SPDX-License-Identifier: Apache-2.0
// Copyright 2026 The Cutaway Authors
// The browser client, wired: the store (store.ts: the scene as the server has it), the connection
// (connection.ts), the view (frames.ts), input on it (input.ts) and the panel (panel.ts). Each
// module registers its own listeners when imported; this one starts the connection.

import { connect, change } from "./connection.js";
import { onFrame, sendSize, showOrientation } from "./frames.js";
import { interactiveQuality, listVolumes } from "./panel.js";
import "./input.js";
import { takeStoredScene } from "./store.js";
import { $ } from "./ui.js";

takeStoredScene();
connect({
  frame: (buf) => void onFrame(buf),
  view: showOrientation,
  opened: async (hello) => {
    $("pacs").hidden = !(hello.capabilities ?? []).includes("pacs");
    sendSize();
    await listVolumes();
  },
  restored: sendSize,
  // The still quality comes with the scene (the server's start scene, or the one restored); the
  // quality while moving is the session's own: the panel's, on every connect (a new session's
  // default holds no frame rate).
  ready: async () => {
    await change("quality", { interactive: interactiveQuality() });
  },
});
