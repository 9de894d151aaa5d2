// The teaching page: shows the session's frames, sends keys (and a gamepad's, as keys)
// and clicks on the frame (where, as fractions of its size), answers the server's pings
// so that it can measure the round trip and the clock offset.
"use strict";
(() => {
  const token = new URLSearchParams(location.search).get("token") || "";
  const frame = document.getElementById("frame");
  const status = document.getElementById("status");
  const help = document.getElementById("help");
  const teachingHelp = help.textContent;
  const NAMES = {
    ArrowLeft: "left", ArrowRight: "right", ArrowUp: "up", ArrowDown: "down",
    " ": "space", Escape: "escape", Tab: "tab", Backspace: "backspace", Enter: "return",
    Home: "home", End: "end",
  };
  const NUMPAD = { Subtract: "keypad -", Add: "keypad +" };
  const DEAD_ZONE = 0.5;
  const STALL_MS = 1000;
  let socket = null;
  let keyMap = [];          // [coordinate, minus key, plus key] rows, from the server
  let heard = 0;            // performance.now() of the server's last message
  let roundTrip = null;
  let finished = false;
  let shown = null;         // the object URL on screen
  let frames = 0;
  const held = new Set();   // keys held on the keyboard
  let padHeld = new Set();  // keys the gamepad holds

  const clock = (stamp) => performance.timeOrigin + (stamp === undefined ? performance.now() : stamp);

  function say(state, text) {
    status.dataset.state = state;
    status.textContent = text;
  }

  function send(message) {
    if (socket && socket.readyState === WebSocket.OPEN) socket.send(JSON.stringify(message));
  }

  function press(key, down, stamp) {
    send({ type: "key", key: key, down: down, t: clock(stamp) });
  }

  function keyName(event) {
    if (event.code && event.code.startsWith("Numpad")) {
      const rest = event.code.slice(6);
      if (/^[0-9]$/.test(rest)) return "keypad " + rest;
      if (NUMPAD[rest]) return NUMPAD[rest];
    }
    if (NAMES[event.key]) return NAMES[event.key];
    return event.key && event.key.length === 1 ? event.key.toLowerCase() : null;
  }

  window.addEventListener("keydown", (event) => {
    if (event.ctrlKey || event.metaKey || event.altKey) return;
    const key = keyName(event);
    if (key === null) return;
    event.preventDefault();
    if (event.repeat || held.has(key)) return;
    held.add(key);
    press(key, true, event.timeStamp);
  });

  window.addEventListener("keyup", (event) => {
    const key = keyName(event);
    if (key === null || !held.has(key)) return;
    event.preventDefault();
    held.delete(key);
    press(key, false, event.timeStamp);
  });

  frame.addEventListener("mousedown", (event) => {
    if (event.button !== 0) return;
    const box = frame.getBoundingClientRect();
    if (box.width <= 0 || box.height <= 0) return;
    const within = (value) => Math.min(Math.max(value, 0), 1);
    event.preventDefault();
    send({
      type: "click",
      x: within((event.clientX - box.left) / box.width),
      y: within((event.clientY - box.top) / box.height),
    });
  });

  function letGo() {
    held.clear();
    padHeld = new Set();
    send({ type: "blur" });
  }
  window.addEventListener("blur", letGo);
  document.addEventListener("visibilitychange", () => { if (document.hidden) letGo(); });

  function padKeys(pad) {
    const want = new Set();
    const button = (n) => pad.buttons[n] && pad.buttons[n].pressed;
    keyMap.forEach(([, minus, plus], i) => {
      const axis = pad.axes[i];
      if (axis === undefined) return;
      const value = i === 1 ? -axis : axis;  // the stick pushed up is up
      if (value > DEAD_ZONE) want.add(plus);
      else if (value < -DEAD_ZONE) want.add(minus);
    });
    const dpad = [[0, 14, 15], [1, 13, 12]];  // coordinate, minus button, plus button
    for (const [i, minus, plus] of dpad) {
      if (!keyMap[i]) continue;
      if (button(minus)) want.add(keyMap[i][1]);
      if (button(plus)) want.add(keyMap[i][2]);
    }
    if (button(9)) want.add("p");
    if (button(1)) want.add("backspace");
    if (button(3)) want.add("space");
    return want;
  }

  function pollPads() {
    if (!navigator.getGamepads) return;
    const want = new Set();
    for (const pad of navigator.getGamepads()) {
      if (pad && pad.connected) padKeys(pad).forEach((key) => want.add(key));
    }
    for (const key of want) if (!padHeld.has(key)) press(key, true);
    for (const key of padHeld) if (!want.has(key)) press(key, false);
    padHeld = want;
  }

  function show(blob) {
    const url = URL.createObjectURL(blob);
    const old = shown;
    shown = url;
    frame.onload = () => {
      if (old) URL.revokeObjectURL(old);
      send({ type: "shown" });  // ready for the next frame
    };
    frame.src = url;
    frames += 1;
    frame.dataset.frames = String(frames);
  }

  function onMessage(event) {
    heard = performance.now();
    if (typeof event.data !== "string") {
      show(event.data);
      return;
    }
    const message = JSON.parse(event.data);
    if (finished) return;
    if (message.type === "ping") {
      send({ type: "pong", s: message.s, b: clock() });
      roundTrip = message.rtt_ms;
      const trip = roundTrip === null ? "" : ` · round trip ${roundTrip.toFixed(0)} ms`;
      say("connected", `connected · ${message.state}${trip}`);
    } else if (message.type === "hello") {
      keyMap = message.keys;
      document.title = message.title;
      help.textContent = typeof message.help === "string" ? message.help : teachingHelp;
    } else if (message.type === "end") {
      finished = true;
      say("ended", "The session has ended; the run is saved. You may close this page.");
    }
  }

  const REFUSALS = {
    1007: "The server did not understand this page.",
    1009: "The page sent a message that was too long.",
    4429: "The page sent too many messages.",
  };

  function connect() {
    const scheme = location.protocol === "https:" ? "wss://" : "ws://";
    socket = new WebSocket(`${scheme}${location.host}/socket?token=${encodeURIComponent(token)}`);
    socket.binaryType = "blob";
    socket.onopen = () => { heard = performance.now(); };
    socket.onmessage = onMessage;
    socket.onclose = (event) => {
      socket = null;
      if (finished) return;
      if (event.code === 4409) {  // the teacher's own page may still be leaving: try again
        say("busy", "Another teacher is connected to this session; trying again…");
        setTimeout(connect, 2000);
        return;
      }
      if (REFUSALS[event.code]) {
        finished = true;
        say("refused", REFUSALS[event.code]);
        return;
      }
      say("lost", "Connection lost: the session is paused. Reconnecting…");
      setTimeout(connect, 1000);
    };
  }

  setInterval(() => {
    pollPads();
    if (socket && socket.readyState === WebSocket.OPEN && performance.now() - heard > STALL_MS) {
      say("stalled", "The connection is stalled: the session is paused until it recovers.");
    }
  }, 16);
  connect();
})();
