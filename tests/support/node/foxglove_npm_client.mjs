// The official Foxglove WebSocket client (`@foxglove/ws-protocol`, over the `ws` package) against
// a cartlab live view, as a viewer built on it connects: offering only the client's own
// subprotocol (`FoxgloveClient.SUPPORTED_SUBPROTOCOL`, "foxglove.websocket.v1").
//
// Usage: node foxglove_npm_client.mjs URL TOPIC COUNT
// Subscribes to TOPIC, waits for COUNT of its messages (10 s at most), and prints one JSON line:
// {subprotocol, serverName, channels: [{topic, encoding, schemaName, schemaEncoding}], topic,
//  received, firstMessage (decoded JSON), messages (the first 100, decoded), logTimesNs: [...]}.
// A channel whose encoding is not JSON (the 3D scene's protobuf) is not decoded: its messages
// are reported as {hex: ...}, its bytes as received.
// Exits 1 on an error or a timeout.
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;

const [url, topic, countText] = process.argv.slice(2);
const wanted = Number(countText);
const ws = new WebSocket(url, [FoxgloveClient.SUPPORTED_SUBPROTOCOL]);
const client = new FoxgloveClient({ ws });
const report = { subprotocol: null, serverName: null, channels: [], topic, received: 0, firstMessage: null, messages: [], logTimesNs: [] };
let subscription = null;
let subscribedEncoding = null;
const decoder = new TextDecoder();

let finished = false;
const finish = (code, why) => {
  if (finished) return;
  finished = true;
  if (why) report.error = String(why);
  client.close();
  // Exit once the report is written: a pipe takes 64 KiB at a time.
  process.stdout.write(JSON.stringify(report) + "\n", () => process.exit(code));
};
const timer = setTimeout(() => finish(1, `timed out with ${report.received} of ${wanted} messages`), 10000);

client.on("open", () => {
  report.subprotocol = ws.protocol;
});
client.on("error", (e) => finish(1, e?.message ?? e));
client.on("close", () => finish(1, "the server closed the connection"));
client.on("serverInfo", (info) => {
  report.serverName = info.name;
});
client.on("advertise", (channels) => {
  for (const c of channels) {
    report.channels.push({ topic: c.topic, encoding: c.encoding, schemaName: c.schemaName, schemaEncoding: c.schemaEncoding });
    if (c.topic === topic && subscription === null) {
      subscription = client.subscribe(c.id);
      subscribedEncoding = c.encoding;
    }
  }
});
client.on("message", ({ subscriptionId, timestamp, data }) => {
  if (finished || subscriptionId !== subscription) return;
  report.received += 1;
  report.logTimesNs.push(timestamp.toString());
  const decoded =
    subscribedEncoding === "json"
      ? JSON.parse(decoder.decode(data))
      : { hex: Buffer.from(data.buffer, data.byteOffset, data.byteLength).toString("hex") };
  if (report.firstMessage === null) {
    report.firstMessage = decoded;
  }
  if (report.messages.length < 100) {
    report.messages.push(decoded);
  }
  if (report.received >= wanted) {
    clearTimeout(timer);
    finish(0);
  }
});
