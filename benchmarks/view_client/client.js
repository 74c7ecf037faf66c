// bench_view.py's Foxglove client: FoxgloveClient of @foxglove/ws-protocol (Foxglove's own
// client library) over the `ws` package, subscribed to every advertised topic of `topics`.
// For each message it keeps the header stamp of its CDR payload (bytes 4-11 after the
// encapsulation header: sec int32, nanosec uint32, as a decimal string) and the wall time it
// arrived [ns]; on SIGTERM
// (or after `seconds`) it writes them as JSON to `out` and exits.
// usage: node client.js URL OUT SECONDS TOPIC...
"use strict";
const fs = require("fs");
const { FoxgloveClient } = require("@foxglove/ws-protocol");
const WebSocket = require("ws");

const [url, out, seconds, ...topics] = process.argv.slice(2);
// foxglove-sdk servers (flm view, foxglove_bridge 3.x) speak foxglove.sdk.v1 only
const ws = new WebSocket(url, ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const bySubscription = new Map();
const got = {};  // topic -> [[stamp_ns, arrival_ns], ...]
const t0 = process.hrtime.bigint();
const wall0 = BigInt(Date.now()) * 1000000n;
const now = () => Number(wall0 + (process.hrtime.bigint() - t0));

client.on("advertise", (channels) => {
  for (const channel of channels) {
    if (topics.includes(channel.topic) && !got[channel.topic]) {
      got[channel.topic] = [];
      bySubscription.set(client.subscribe(channel.id), channel.topic);
    }
  }
});
client.on("message", ({ subscriptionId, data }) => {
  const topic = bySubscription.get(subscriptionId);
  const view = new DataView(data.buffer, data.byteOffset, data.byteLength);
  // exact as a string: a stamp in ns is beyond a double's 53 bits
  const stamp = data.byteLength >= 12
    ? (BigInt(view.getInt32(4, true)) * 1000000000n + BigInt(view.getUint32(8, true))).toString()
    : "-1";
  got[topic].push([stamp, now()]);
});
client.on("error", (err) => { console.error(`client error: ${err}`); });
let written = false;
const finish = () => {
  if (written) return;
  written = true;
  fs.writeFileSync(out, JSON.stringify(got));
  process.exit(0);
};
process.on("SIGTERM", finish);
setTimeout(finish, Number(seconds) * 1000);
