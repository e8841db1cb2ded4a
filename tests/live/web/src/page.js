// The browser side of tests/live/test_live_browser.py: a page that watches the rig through the
// live server with the Foxglove WebSocket protocol client (@foxglove/ws-protocol), decodes the
// ROS 2 CDR messages in the page (@foxglove/rosmsg parses the ros2msg schema text the server
// advertises, @foxglove/rosmsg2-serialization reads and writes CDR), draws a live plot of the C1
// slip speed and the turbine speed, and publishes one apply-pressure command (client publish).
//
// Query parameters: ws (server URL), ns (rig namespace, default /clutch_rig), until (sim time [s]
// after which, once the 3rd gear is seen, the run counts as complete), pressure (the command's
// value [Pa]), refuse (a topic whose first subscription is made to a channel id the server does
// not know, so that the server refuses it: the test of the retry below).
//
// A refused subscription is made again. foxglove-sdk (0.30) sends a channel's advertisement to a
// client before it enters the channel in that client's table (ConnectedClient::advertise_channels),
// so a client that subscribes as soon as it reads the advertisement can be answered "Unknown
// channel ID" for a channel that exists (seen in fresh-clone CI runs, docs/live.md).
//
// Everything it sees goes into window.liveResult, which the test's driver reads; `stage` moves
// connecting -> watching -> command_sent -> command_accepted -> done (or failed, with `error`).

import { parse } from "@foxglove/rosmsg";
import { MessageReader, MessageWriter } from "@foxglove/rosmsg2-serialization";
import { FoxgloveClient } from "@foxglove/ws-protocol";

const query = new URLSearchParams(window.location.search);
const wsUrl = query.get("ws") ?? "ws://localhost:8765";
const ns = query.get("ns") ?? "/clutch_rig";
const until = Number(query.get("until") ?? "2.4");
const pressure = Number(query.get("pressure") ?? "123456.0");
const refuse = query.get("refuse");
const REFUSED_ID_OFFSET = 1000000; // no server of this test has that many channels
const MAX_RETRIES = 5;
const TOPIC = {
  state: `${ns}/state`,
  friction: `${ns}/friction`,
  diagnostics: `${ns}/diagnostics`,
  command: `${ns}/cmd/apply_pressure`,
};

const result = {
  stage: "connecting",
  error: null,
  url: wsUrl,
  serverCapabilities: [],
  advertised: [],
  schemas: {},
  // phaseGaps[i]: the sim time from the message before phases[i]'s first message to that message
  // (i > 0; the sim publishes every 1 ms of sim time, so a gap of more than that means messages
  // were lost on the way: a best-effort topic, and a viewer too slow for the server's backlog);
  // maxGap / maxGapAt: the largest such step of the whole stream and the sim time it ended at
  state: { count: 0, finite: 0, nonFinite: 0, phases: [], phaseStarts: [], phaseGaps: [],
           firstSimTime: null, lastSimTime: null, maxGap: 0, maxGapAt: null },
  friction: { count: 0, c1Found: 0 },
  diagnostics: { count: 0, last: null },
  command: { baselineAccepted: null, baselineRejected: null, acceptedAfter: null,
             rejectedAfter: null, pressure, sentAt: null, diagnosticsSince: 0 },
  refusedAdvertisement: null,
  resubscribed: {}, // topic -> number of subscriptions made again after the server refused one
  plotPoints: 0,
};
window.liveResult = result;

function fail(message) {
  result.error = String(message);
  result.stage = "failed";
  console.error(`live page: ${message}`);
}

function allFinite(values) {
  for (const v of values) {
    if (!Number.isFinite(v)) return false;
  }
  return true;
}

// -- the plot ---------------------------------------------------------------------------------
const canvas = document.getElementById("plot");
const ctx = canvas.getContext("2d");
const slip = []; // [sim_time, C1 slip speed rad/s]
const turbine = []; // [sim_time, turbine speed rad/s]
const phaseAt = []; // [sim_time, phase]
const PHASE_COLOURS = ["#e8f0fe", "#fff4e5", "#fde8e8", "#e6f4ea"];
const PHASE_NAMES = ["2nd", "torque", "inertia", "3rd"];

function draw() {
  const w = canvas.width;
  const h = canvas.height;
  const pad = 40;
  ctx.fillStyle = "#ffffff";
  ctx.fillRect(0, 0, w, h);
  const tMax = Math.max(until, result.state.lastSimTime ?? 0, 0.1);
  const x = (t) => pad + ((w - 2 * pad) * t) / tMax;
  // phase bands
  for (let i = 0; i < phaseAt.length; i++) {
    const [t0, ph] = phaseAt[i];
    const t1 = i + 1 < phaseAt.length ? phaseAt[i + 1][0] : (result.state.lastSimTime ?? t0);
    ctx.fillStyle = PHASE_COLOURS[ph] ?? "#eeeeee";
    ctx.fillRect(x(t0), pad, Math.max(1, x(t1) - x(t0)), h - 2 * pad);
    ctx.fillStyle = "#555555";
    ctx.font = "12px sans-serif";
    ctx.fillText(PHASE_NAMES[ph] ?? String(ph), x(t0) + 3, pad + 14);
  }
  let lo = 0;
  let hi = 1;
  for (const series of [slip, turbine]) {
    for (const [, v] of series) {
      if (v < lo) lo = v;
      if (v > hi) hi = v;
    }
  }
  const y = (v) => h - pad - ((h - 2 * pad) * (v - lo)) / (hi - lo);
  ctx.strokeStyle = "#000000";
  ctx.lineWidth = 1;
  ctx.strokeRect(pad, pad, w - 2 * pad, h - 2 * pad);
  const line = (points, colour) => {
    ctx.strokeStyle = colour;
    ctx.lineWidth = 2;
    ctx.beginPath();
    points.forEach(([t, v], i) => (i === 0 ? ctx.moveTo(x(t), y(v)) : ctx.lineTo(x(t), y(v))));
    ctx.stroke();
  };
  line(turbine, "#1f77b4");
  line(slip, "#d62728");
  ctx.fillStyle = "#000000";
  ctx.font = "14px sans-serif";
  ctx.fillText(
    `live: turbine speed (blue), C1 slip speed (red) [rad/s] vs sim time [s]; ` +
      `${result.state.count} state messages`, pad, 24);
  ctx.fillText(`0`, pad - 4, h - pad + 16);
  ctx.fillText(`${tMax.toFixed(2)} s`, w - pad - 30, h - pad + 16);
  ctx.fillText(`${hi.toFixed(0)}`, 2, pad + 4);
  ctx.fillText(`${Math.abs(lo) < 0.5 ? 0 : lo.toFixed(0)}`, 2, h - pad);
  result.plotPoints = slip.length + turbine.length;
}
setInterval(draw, 100);

// -- the connection ---------------------------------------------------------------------------
const readers = new Map(); // subscription id -> {topic, reader}
const requested = new Map(); // channel id asked for -> {channel, subscription id, reader}
const channels = new Map(); // topic -> advertised channel
let commandChannel = null;
const COMMANDS_SENT = 2; // well-formed ones: one as CDR, one as JSON
let turbineIndex = -1;

// foxglove-sdk servers speak the same protocol under the name "foxglove.sdk.v1"; the client
// library (since 0.7.5) leaves the subprotocol to the WebSocket it is given
const client = new FoxgloveClient({
  ws: new WebSocket(wsUrl, ["foxglove.sdk.v1", FoxgloveClient.SUPPORTED_SUBPROTOCOL]),
});
client.on("error", (e) => fail(`websocket error: ${e?.message ?? e}`));
client.on("close", () => {
  if (result.stage !== "done" && result.stage !== "failed") fail("connection closed");
});
client.on("serverInfo", (info) => {
  result.serverCapabilities = info.capabilities;
  result.stage = "watching";
});

client.on("advertise", (list) => {
  for (const ch of list) {
    channels.set(ch.topic, ch);
    result.advertised.push(ch.topic);
    result.schemas[ch.topic] = { name: ch.schemaName, encoding: ch.schemaEncoding,
                                 messageEncoding: ch.encoding };
    if ([TOPIC.state, TOPIC.friction, TOPIC.diagnostics].includes(ch.topic)) {
      if (ch.encoding !== "cdr" || ch.schemaEncoding !== "ros2msg") {
        fail(`${ch.topic}: encoding ${ch.encoding}/${ch.schemaEncoding}, expected cdr/ros2msg`);
        continue;
      }
      const reader = new MessageReader(parse(ch.schema, { ros2: true }));
      subscribe(ch, reader, ch.topic === refuse ? ch.id + REFUSED_ID_OFFSET : ch.id);
    }
  }
  maybeSendCommand();
});

function subscribe(ch, reader, channelId) {
  const subscriptionId = client.subscribe(channelId);
  readers.set(subscriptionId, { topic: ch.topic, reader });
  requested.set(channelId, { ch, subscriptionId, reader });
}

// "Unknown channel ID: N" answers a subscription to N: make it again to the channel asked for,
// while that channel is still advertised
client.on("status", ({ level, message }) => {
  const m = /Unknown channel ID: (\d+)/.exec(message);
  if (!m) {
    if (level >= 2) console.error(`live page: server error: ${message}`);
    return;
  }
  const asked = requested.get(Number(m[1]));
  if (!asked) return;
  requested.delete(Number(m[1]));
  readers.delete(asked.subscriptionId);
  const { ch } = asked;
  const tries = (result.resubscribed[ch.topic] ?? 0) + 1;
  if (tries > MAX_RETRIES) {
    fail(`the server refused ${MAX_RETRIES + 1} subscriptions to ${ch.topic}: ${message}`);
    return;
  }
  result.resubscribed[ch.topic] = tries;
  setTimeout(() => {
    if (channels.get(ch.topic) === ch) subscribe(ch, asked.reader, ch.id);
  }, 50 * tries);
});

client.on("unadvertise", (ids) => {
  for (const [topic, ch] of channels) {
    if (ids.includes(ch.id) && topic === TOPIC.state) maybeDone(true);
  }
});

client.on("message", ({ subscriptionId, data }) => {
  const sub = readers.get(subscriptionId);
  if (!sub) return;
  let msg;
  try {
    msg = sub.reader.readMessage(new Uint8Array(data.buffer, data.byteOffset, data.byteLength));
  } catch (e) {
    fail(`cannot decode ${sub.topic}: ${e}`);
    return;
  }
  if (sub.topic === TOPIC.state) onState(msg);
  else if (sub.topic === TOPIC.friction) onFriction(msg);
  else if (sub.topic === TOPIC.diagnostics) onDiagnostics(msg);
});

// one point per sim time (the paused sim repeats t = 0 at 1 kHz)
function addPoint(series, t, v) {
  const last = series[series.length - 1];
  if (last === undefined || t > last[0]) series.push([t, v]);
  else if (t === last[0]) last[1] = v;
}

function onState(msg) {
  const s = result.state;
  s.count += 1;
  const values = [msg.sim_time, ...msg.angle, ...msg.angular_velocity,
                  ...msg.angular_acceleration, ...msg.shaft_torque];
  if (allFinite(values) && msg.angular_velocity.length > 0) s.finite += 1;
  else s.nonFinite += 1;
  if (s.firstSimTime === null) s.firstSimTime = msg.sim_time;
  const step = s.lastSimTime === null ? 0 : msg.sim_time - s.lastSimTime;
  if (step > s.maxGap) {
    s.maxGap = step;
    s.maxGapAt = msg.sim_time;
  }
  s.lastSimTime = msg.sim_time;
  if (s.phases.length === 0 || s.phases[s.phases.length - 1] !== msg.phase) {
    s.phases.push(msg.phase);
    s.phaseStarts.push(msg.sim_time);
    s.phaseGaps.push(step);
    phaseAt.push([msg.sim_time, msg.phase]);
  }
  if (turbineIndex < 0) turbineIndex = msg.coordinate_names.indexOf("turbine");
  if (turbineIndex >= 0) addPoint(turbine, msg.sim_time, msg.angular_velocity[turbineIndex]);
  maybeDone(false);
}

function onFriction(msg) {
  result.friction.count += 1;
  const c1 = msg.elements.find((e) => e.name === "C1");
  if (c1) {
    result.friction.c1Found += 1;
    addPoint(slip, msg.sim_time, c1.slip_speed);
  }
}

function onDiagnostics(msg) {
  const d = result.diagnostics;
  d.count += 1;
  d.last = { status: msg.status, accepted: Number(msg.commands_accepted),
             rejected: Number(msg.commands_rejected), steps: Number(msg.steps) };
  const c = result.command;
  if (c.baselineAccepted === null) {
    c.baselineAccepted = d.last.accepted;
    c.baselineRejected = d.last.rejected;
    maybeSendCommand();
  } else if (c.sentAt !== null && c.acceptedAfter === null) {
    // settled: both commands counted, or something rejected, or 100 diagnostics (10 s while the
    // sim runs: a bound, not a wait a loaded machine should reach) passed
    c.diagnosticsSince += 1;
    if (d.last.accepted - c.baselineAccepted >= COMMANDS_SENT ||
        d.last.rejected !== c.baselineRejected || c.diagnosticsSince >= 100) {
      c.acceptedAfter = d.last.accepted;
      c.rejectedAfter = d.last.rejected;
      result.stage = "command_accepted";
    }
  }
  maybeDone(false);
}

// Once the command topic's schema is known and a baseline of the sim's counters is in: advertise
// a topic the server must refuse, then on the apply-pressure topic, as CDR and as JSON, one
// malformed message and one well-formed command each.
function maybeSendCommand() {
  const ch = channels.get(TOPIC.command);
  if (commandChannel !== null || !ch || result.command.baselineAccepted === null) return;
  if (!result.serverCapabilities.includes("clientPublish")) {
    fail("the server does not offer clientPublish");
    return;
  }
  const refused = client.advertise({ topic: TOPIC.state, encoding: "cdr",
                                     schemaName: channels.get(TOPIC.state)?.schemaName ?? "" });
  client.sendMessage(refused, new Uint8Array([0, 1, 0, 0, 1, 2, 3, 4]));
  result.refusedAdvertisement = TOPIC.state;
  commandChannel = client.advertise({ topic: TOPIC.command, encoding: "cdr",
                                      schemaName: ch.schemaName, schemaEncoding: "ros2msg",
                                      schema: ch.schema });
  client.sendMessage(commandChannel, new Uint8Array([0, 1, 0])); // malformed: dropped by live
  const writer = new MessageWriter(parse(ch.schema, { ros2: true }));
  const now = Date.now();
  const bytes = writer.writeMessage({
    header: { stamp: { sec: Math.floor(now / 1000), nanosec: (now % 1000) * 1e6 }, frame_id: "" },
    element: "C1",
    pressure,
  });
  client.sendMessage(commandChannel, bytes);
  // the same command as JSON (the server also offers the json encoding): one malformed, one good
  const jsonChannel = client.advertise({ topic: TOPIC.command, encoding: "json",
                                         schemaName: ch.schemaName });
  const text = new TextEncoder();
  client.sendMessage(jsonChannel, text.encode("{\"element\": \"C1\", \"pressure\": "));
  client.sendMessage(jsonChannel, text.encode(JSON.stringify({
    header: { stamp: { sec: Math.floor(now / 1000), nanosec: (now % 1000) * 1e6 } },
    element: "C1",
    pressure,
  })));
  result.command.sentAt = now;
  result.stage = "command_sent";
}

let thirdSeenAtCount = null;
function maybeDone(unadvertised) {
  if (result.stage === "done" || result.stage === "failed") return;
  const s = result.state;
  if (s.phases.includes(3) && thirdSeenAtCount === null) thirdSeenAtCount = s.count;
  const complete = thirdSeenAtCount !== null && (s.lastSimTime >= until || unadvertised);
  // and the sim's final diagnostics are in (the test reads their status and counters: waiting
  // for them here, not for a fixed time after the last state, however late a loaded machine
  // delivers them)
  const finished = result.diagnostics.last?.status === "finished";
  if (complete && finished && result.command.acceptedAfter !== null) {
    draw();
    result.stage = "done";
  }
}
