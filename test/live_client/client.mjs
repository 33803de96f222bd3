// The Foxglove WebSocket client of test/test_live.py, on Foxglove's own client
// library (@foxglove/ws-protocol, pinned in package.json / package-lock.json).
//
//   node client.mjs URL SECONDS [TOPIC]    subscribe to every advertised channel
//   node client.mjs URL SECONDS garbage    send bytes that are no protocol message
//
// It connects again every 0.1 s until the server is up (for at most 60 s), then
// stays SECONDS: from its first message on TOPIC when one is given (a graph that
// starts sampling late, on a loaded machine, still gives it SECONDS of them),
// otherwise from the connection.
// Prints one JSON object a line on stdout: {"event": "open"}, "serverInfo",
// "advertise" (id, topic, encoding, schemaName, schema, schemaEncoding),
// "message" (channel id, topic, log time and receive time in ns as strings,
// data in base64), "close" (code, reason), "error" (message); then "end".
import wsProtocol from "@foxglove/ws-protocol";
import WebSocket from "ws";

const { FoxgloveClient } = wsProtocol;  // a CommonJS module
// foxglove-sdk 0.30 accepts only the subprotocol "foxglove.sdk.v1" (the same v1 messages
// the library parses; the library itself still names "foxglove.websocket.v1").
const SUBPROTOCOL = "foxglove.sdk.v1";

const [url, secondsText, mode] = process.argv.slice(2);
const fromTopic = mode === "garbage" ? undefined : mode;
const seconds = Number(secondsText ?? "3");
const out = (obj) => process.stdout.write(JSON.stringify(obj) + "\n");
const nowNs = () =>
  (BigInt(Math.round(performance.timeOrigin * 1e3)) * 1000n +
    BigInt(Math.round(performance.now() * 1e6))).toString();

let finished = false;
const finish = () => {
  if (finished) return;
  finished = true;
  out({ event: "end" });
  process.stdout.write("", () => process.exit(0));
};
const giveUp = setTimeout(() => { out({ event: "error", message: "no server" }); finish(); },
                          60000);

function opened(ws) {
  clearTimeout(giveUp);
  out({ event: "open" });
}

let leaving = false;
function stay(ws) {
  if (leaving) return;
  leaving = true;
  setTimeout(() => { ws.close(); setTimeout(finish, 200); }, seconds * 1000);
}

function connect() {
  const ws = new WebSocket(url, [SUBPROTOCOL]);
  let isOpen = false;
  ws.on("open", () => { isOpen = true; });
  ws.on("error", (err) => {
    if (!isOpen) { setTimeout(connect, 100); return; }  // not up yet
    out({ event: "error", message: String(err.message ?? err) });
  });
  const closed = (code, reason) => {
    if (!isOpen) return;
    out({ event: "close", code, reason });
    finish();
  };
  if (mode === "garbage") {
    ws.on("open", () => {
      stay(ws);
      opened(ws);
      // Not JSON, then JSON that is no operation, then a binary frame of an unknown opcode.
      ws.send("this is not a foxglove message {");
      ws.send(JSON.stringify({ op: "noSuchOperation", junk: [1, 2, 3] }));
      ws.send(Buffer.from([0xff, 0x00, 0x13, 0x37, 0xde, 0xad]));
    });
    ws.on("close", (code, reason) => closed(code, reason.toString()));
    return;
  }
  const client = new FoxgloveClient({ ws });
  const topics = new Map();  // subscription id -> [channel id, topic]
  client.on("open", () => { opened(ws); if (fromTopic === undefined) stay(ws); });
  client.on("serverInfo", (info) =>
    out({ event: "serverInfo", name: info.name, capabilities: info.capabilities }));
  client.on("advertise", (channels) => {
    for (const ch of channels) {
      out({ event: "advertise", id: ch.id, topic: ch.topic, encoding: ch.encoding,
            schemaName: ch.schemaName, schema: ch.schema,
            schemaEncoding: ch.schemaEncoding ?? null });
      topics.set(client.subscribe(ch.id), [ch.id, ch.topic]);
    }
  });
  client.on("message", ({ subscriptionId, timestamp, data }) => {
    const [channel, topic] = topics.get(subscriptionId) ?? [null, null];
    if (topic === fromTopic) stay(ws);
    out({ event: "message", channel, topic, log_time_ns: timestamp.toString(),
          receive_ns: nowNs(),
          data: Buffer.from(data.buffer, data.byteOffset, data.byteLength).toString("base64") });
  });
  client.on("close", (event) => closed(event.code ?? null, String(event.reason ?? "")));
}

connect();
