// An independent Foxglove WebSocket client (Foxglove's own @foxglove/ws-protocol, over `ws`):
//   node foxglove_client.mjs URL SECONDS [stall|garbage]
// subscribes to every channel the server advertises, prints "subscribed N" once it has, and
// when the server closes the connection (or after SECONDS) prints one JSON object: the
// channels as advertised (topic, encoding, schemaName, schemaEncoding, schema), the messages
// received per topic, and every message of the Grid topics as received (their JSON text).
// "stall": subscribe, then never read again (the socket paused); "garbage": send bytes that are
// no protocol message, then behave as a normal client.
import wsProtocol from "@foxglove/ws-protocol"; // CommonJS: no named exports
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const [url, seconds, mode] = process.argv.slice(2);
const ws = new WebSocket(url, ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const channels = new Map(); // id -> channel
const bySubscription = new Map(); // subscription id -> topic
const counts = {};
const grids = {};
const decoder = new TextDecoder();
let done = false;

function finish(why) {
  if (done) return;
  done = true;
  const out = { why, channels: [...channels.values()], counts, grids };
  process.stdout.write(JSON.stringify(out) + "\n", () => process.exit(0));
}

client.on("open", () => {
  if (mode === "garbage") {
    ws.send(Buffer.from([0xff, 0x00, 0x13, 0x37, 0x42]));
    ws.send("{not json");
    ws.send(JSON.stringify({ op: "subscribe", subscriptions: [{ id: "x", channelId: -1 }] }));
  }
});
client.on("advertise", (chans) => {
  for (const ch of chans) {
    channels.set(ch.id, ch);
    bySubscription.set(client.subscribe(ch.id), ch.topic);
  }
  process.stdout.write(`subscribed ${channels.size}\n`);
  if (mode === "stall") ws._socket.pause();
});
client.on("message", ({ subscriptionId, data }) => {
  const topic = bySubscription.get(subscriptionId);
  counts[topic] = (counts[topic] ?? 0) + 1;
  const ch = [...channels.values()].find((c) => c.topic === topic);
  if (ch.schemaName === "foxglove.Grid") {
    (grids[topic] ??= []).push(decoder.decode(new Uint8Array(data.buffer, data.byteOffset, data.byteLength)));
  }
});
client.on("error", (e) => process.stderr.write(`client error: ${e?.message ?? e}\n`));
client.on("close", () => finish("closed"));
setTimeout(() => finish("timeout"), Number(seconds) * 1000);
