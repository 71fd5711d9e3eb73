// The live page: notes go to the server over a WebSocket as they are played (the picture's keys,
// the computer's keys, a Web MIDI keyboard), poses come back as the model makes them and are drawn
// over the clips' background with the clips' style; the keys light as they sound.
"use strict";
(function () {
  const canvas = document.getElementById("view");
  const context = canvas.getContext("2d");
  const client = Math.random().toString(36).slice(2, 10);
  const live = {
    config: null,
    received: new Map(), // frame -> {xy, normalized, ready}
    nextFrame: 0, // the first frame not yet received (a reconnect resumes here)
    extras: [], // ms: key press -> its pose drawn, less the model's delay
    socket: null,
    connections: 0,
    sent: new Map(), // note id -> {sentAt, t, frame}
    lit: new Map(), // pitch -> notes sounding
    latest: null,
    dirty: true,
    epoch: null, // the session's; another after a restart
  };
  const KEEP_FRAMES = 3000; // poses kept on the page (100 s at 30 fps), for the tests and a look back
  window.live = live;
  let background = null;
  let noteId = 0;
  let octave = 0;

  // ---------------------------------------------------------------- the connection
  function connect() {
    const scheme = location.protocol === "https:" ? "wss" : "ws";
    const epoch = live.epoch === null ? "" : `&epoch=${live.epoch}`;
    const socket = new WebSocket(`${scheme}://${location.host}/ws?from=${live.nextFrame}${epoch}`);
    live.socket = socket;
    socket.onopen = () => {
      live.connections += 1;
      setState("live", "live");
    };
    socket.onmessage = (event) => {
      for (const message of JSON.parse(event.data)) handle(message);
    };
    socket.onclose = () => {
      if (live.socket !== socket) return;
      setState("lost", "reconnecting…");
      setTimeout(connect, 250);
    };
  }

  function setState(kind, text) {
    const badge = document.getElementById("connection");
    badge.className = `state ${kind}`;
    badge.textContent = text;
  }

  function clear() {
    live.received.clear();
    live.nextFrame = 0;
    live.latest = null;
    live.lit.clear();
    live.sent.clear();
    live.dirty = true;
  }

  function handle(message) {
    if (message.type === "hello") {
      // a restart while away, or a server started again: begin from its frame 0
      if (live.epoch !== message.epoch || message.frames < live.nextFrame) clear();
      live.epoch = message.epoch;
      live.lit.clear();
      for (const pitch of message.sounding) live.lit.set(pitch, 1);
      for (const [id, note] of live.sent) if (note.frame === undefined) live.sent.delete(id);
      live.dirty = true;
    } else if (message.type === "poses") {
      for (const pose of message.poses) {
        if (pose.frame < live.nextFrame) continue; // already had it (a resume overlaps)
        live.received.set(pose.frame, pose);
        live.received.delete(pose.frame - KEEP_FRAMES);
        live.nextFrame = pose.frame + 1;
        live.latest = pose;
      }
      live.dirty = true;
      render(); // at once, not at the next animation frame: the screen shows it at its next refresh
    } else if (message.type === "ack") {
      const mine = live.sent.get(message.id);
      if (mine) Object.assign(mine, { t: message.t, frame: message.frame });
    } else if (message.type === "note") {
      const count = live.lit.get(message.pitch) || 0;
      live.lit.set(message.pitch, message.kind === "on" ? count + 1 : Math.max(0, count - 1));
      if (message.source !== `page:${client}`) {
        if (message.kind === "on") sound.start(message.pitch);
        else sound.stop(message.pitch);
      }
      live.dirty = true;
    } else if (message.type === "beat") {
      flashBeat(message.downbeat);
    } else if (message.type === "reset") {
      clear();
      live.epoch = message.epoch;
    }
  }

  // ---------------------------------------------------------------- playing
  function send(kind, pitch, velocity) {
    if (!live.socket || live.socket.readyState !== WebSocket.OPEN) return;
    noteId += 1;
    if (kind === "on") live.sent.set(noteId, { sentAt: performance.now() });
    live.socket.send(JSON.stringify({ type: "note", kind, pitch, velocity, id: noteId, client }));
    if (kind === "on") sound.start(pitch);
    else sound.stop(pitch);
  }
  live.noteOn = (pitch, velocity = 64) => send("on", pitch, velocity);
  live.noteOff = (pitch) => send("off", pitch, 0);

  function inside(points, x, y) {  // a point in a key's outline (its four corners, any shape)
    let within = false;
    for (let i = 0, j = points.length - 1; i < points.length; j = i, i += 1) {
      const [xi, yi] = points[i];
      const [xj, yj] = points[j];
      if ((yi > y) !== (yj > y) && x < ((xj - xi) * (y - yi)) / (yj - yi) + xi) within = !within;
    }
    return within;
  }

  function keyAt(x, y) {
    if (!live.config) return null;
    const keys = live.config.keys;
    for (const black of [true, false]) {
      for (const key of keys) {
        if (key.black === black && inside(key.points, x, y)) return key;
      }
    }
    return null;
  }

  const pointers = new Map(); // pointer id -> pitch
  canvas.addEventListener("pointerdown", (event) => {
    const rect = canvas.getBoundingClientRect();
    const x = ((event.clientX - rect.left) / rect.width) * canvas.width;
    const y = ((event.clientY - rect.top) / rect.height) * canvas.height;
    const key = keyAt(x, y);
    if (!key) return;
    event.preventDefault();
    canvas.setPointerCapture(event.pointerId);
    pointers.set(event.pointerId, key.pitch);
    live.noteOn(key.pitch, key.black ? 70 : 64);
  });
  for (const name of ["pointerup", "pointercancel", "lostpointercapture"]) {
    canvas.addEventListener(name, (event) => {
      const pitch = pointers.get(event.pointerId);
      if (pitch === undefined) return;
      pointers.delete(event.pointerId);
      live.noteOff(pitch);
    });
  }

  const KEYS = "awsedftgyhujk"; // C to C, white and black as on a piano
  const held = new Map(); // key code -> the pitch it started (the octave may change meanwhile)
  window.addEventListener("keydown", (event) => {
    if (event.repeat || event.ctrlKey || event.metaKey || event.altKey) return;
    if (event.target instanceof HTMLSelectElement) return;
    const key = event.key.toLowerCase();
    if (key === "z" || key === "x") {
      octave = Math.max(-2, Math.min(2, octave + (key === "x" ? 1 : -1)));
      document.getElementById("octave").textContent =
        octave === 0 ? "middle C" : `C${4 + octave}`;
      return;
    }
    const step = KEYS.indexOf(key);
    if (step < 0) return;
    const pitch = 60 + 12 * octave + step;
    if (held.has(event.code)) return;
    held.set(event.code, pitch);
    live.noteOn(pitch);
  });
  window.addEventListener("keyup", (event) => {
    const pitch = held.get(event.code);
    if (pitch === undefined) return;
    held.delete(event.code);
    live.noteOff(pitch);
  });
  function releaseAll() {  // the window lost the keys and the pointer: nothing stays down
    for (const pitch of held.values()) live.noteOff(pitch);
    held.clear();
    for (const pitch of pointers.values()) live.noteOff(pitch);
    pointers.clear();
  }
  window.addEventListener("blur", releaseAll);
  document.addEventListener("visibilitychange", () => document.hidden && releaseAll());

  // Web MIDI: a keyboard plugged into this computer
  let midiInputs = [];
  function listenMidi(access) {
    const select = document.getElementById("midi-input");
    const refresh = () => {
      midiInputs = Array.from(access.inputs.values());
      for (const option of Array.from(select.options).slice(1)) option.remove();
      for (const input of midiInputs) {
        const option = document.createElement("option");
        option.value = input.id;
        option.textContent = `MIDI keyboard: ${input.name}`;
        select.append(option);
      }
      if (midiInputs.length && select.value === "screen") select.value = midiInputs[0].id;
      attach();
    };
    const attach = () => {
      for (const input of midiInputs) {
        input.onmidimessage = select.value === input.id ? onMidi : null;
      }
    };
    select.addEventListener("change", attach);
    access.onstatechange = refresh;
    refresh();
  }
  function onMidi(event) {
    const [status, pitch, velocity] = event.data;
    const kind = status & 0xf0;
    if (kind === 0x90 && velocity > 0) live.noteOn(pitch, velocity);
    else if (kind === 0x80 || kind === 0x90) live.noteOff(pitch);
  }
  live.midiMessage = onMidi; // the path a Web MIDI keyboard's messages take

  // ---------------------------------------------------------------- sound
  const sound = {
    context: null,
    buffers: new Map(),
    voices: new Map(),
    enable() {
      if (!this.context) {
        this.context = new AudioContext({ latencyHint: "interactive" });
        this.output = this.context.createDynamicsCompressor(); // chords do not clip
        this.output.connect(this.context.destination);
      }
      this.context.resume();
      for (let pitch = 36; pitch <= 84; pitch += 1) this.load(pitch);
      const latency = (this.context.baseLatency || 0) + (this.context.outputLatency || 0);
      live.audioLatencyMs = 1000 * latency;
      return latency;
    },
    load(pitch) {
      if (this.buffers.has(pitch) || pitch < 21 || pitch > 108) return;
      this.buffers.set(pitch, null);
      fetch(`sample/${pitch}.wav`)
        .then((r) => r.arrayBuffer())
        .then((data) => this.context.decodeAudioData(data))
        .then((buffer) => this.buffers.set(pitch, buffer))
        .catch(() => this.buffers.delete(pitch));
    },
    start(pitch) {
      if (!this.context) return;
      const buffer = this.buffers.get(pitch);
      if (!buffer) return this.load(pitch);
      this.stop(pitch);
      const source = this.context.createBufferSource();
      const gain = this.context.createGain();
      source.buffer = buffer;
      source.connect(gain).connect(this.output);
      source.start();
      this.voices.set(pitch, { source, gain });
    },
    stop(pitch) {
      const voice = this.voices.get(pitch);
      if (!voice || !this.context) return;
      this.voices.delete(pitch);
      const now = this.context.currentTime;
      voice.gain.gain.setTargetAtTime(0, now, 0.05);
      voice.source.stop(now + 0.4);
    },
    click(downbeat) {
      if (!this.context) return;
      const oscillator = this.context.createOscillator();
      const gain = this.context.createGain();
      oscillator.frequency.value = downbeat ? 1760 : 1320;
      gain.gain.setValueAtTime(0.25, this.context.currentTime);
      gain.gain.exponentialRampToValueAtTime(0.001, this.context.currentTime + 0.05);
      oscillator.connect(gain).connect(this.output);
      oscillator.start();
      oscillator.stop(this.context.currentTime + 0.06);
    },
  };
  live.sound = sound;
  document.getElementById("sound").addEventListener("click", (event) => {
    const button = event.currentTarget;
    const on = button.getAttribute("aria-pressed") !== "true";
    button.setAttribute("aria-pressed", String(on));
    button.textContent = on ? "Sound is on" : "Sound on";
    if (on) {
      const latency = sound.enable();
      document.getElementById("delay-note").dataset.audio = String(latency);
      showAudioLatency(latency);
    } else if (sound.context) {
      sound.context.suspend();
    }
  });
  function showAudioLatency(latency) {
    const note = document.getElementById("delay-note");
    note.textContent = `${note.textContent.split(" Sound:")[0]} Sound: played in this browser from the SoundFont's samples, ${(1000 * latency).toFixed(0)} ms from key to loudspeaker.`;
  }

  function flashBeat(downbeat) {
    const dot = document.getElementById("beat");
    dot.className = `beat on${downbeat ? " downbeat" : ""}`;
    setTimeout(() => (dot.className = "beat"), 120);
    sound.click(downbeat);
  }

  // ---------------------------------------------------------------- drawing
  function rgb(color, alpha = 1) {
    return `rgba(${color[0]}, ${color[1]}, ${color[2]}, ${alpha})`;
  }

  function draw() {
    render();
    requestAnimationFrame(draw);
  }

  function render() {
    if (live.dirty && live.config && background) {
      live.dirty = false;
      const { style, limbs, keys, joint_colors: colors } = live.config;
      context.drawImage(background, 0, 0, canvas.width, canvas.height);
      for (const black of [false, true]) {
        for (const key of keys) {
          if (key.black !== black || !live.lit.get(key.pitch)) continue;
          context.fillStyle = black ? "rgba(242, 183, 5, 0.95)" : "rgba(242, 183, 5, 0.55)";
          context.beginPath();
          key.points.forEach(([x, y], i) => (i ? context.lineTo(x, y) : context.moveTo(x, y)));
          context.closePath();
          context.fill();
        }
      }
      const pose = live.latest;
      if (pose) {
        const xy = pose.xy;
        context.lineCap = "round";
        context.lineWidth = style.line_thickness;
        context.strokeStyle = rgb(style.line_color);
        for (const [a, b] of limbs) {
          context.beginPath();
          context.moveTo(xy[2 * a], xy[2 * a + 1]);
          context.lineTo(xy[2 * b], xy[2 * b + 1]);
          context.stroke();
        }
        for (let j = 0; j < colors.length; j += 1) {
          context.fillStyle = rgb(colors[j]);
          context.beginPath();
          context.arc(xy[2 * j], xy[2 * j + 1], style.joint_radius, 0, 2 * Math.PI);
          context.fill();
        }
        measure(pose.frame);
      }
      document.getElementById("frames").textContent = String(live.nextFrame);
    }
  }

  // The extra delay of each of this page's key presses, once the pose of its frame is drawn:
  // (drawn - pressed) - (ready - stamped), ready = (frame + delay) / fps on the server's clock.
  function measure(frame) {
    const drawnAt = performance.now();
    const { fps, delay_frames: delay } = live.config;
    for (const [id, note] of live.sent) {
      if (note.frame === undefined || note.frame > frame) continue;
      const wait = ((note.frame + delay) / fps - note.t) * 1000;
      live.extras.push(drawnAt - note.sentAt - wait);
      live.sent.delete(id);
    }
    showExtras();
  }

  function showExtras() {
    if (!live.extras.length) return;
    const sorted = [...live.extras].sort((a, b) => a - b);
    const at = (q) => sorted[Math.min(sorted.length - 1, Math.floor(q * sorted.length))];
    document.getElementById("extra-last").textContent =
      `${live.extras[live.extras.length - 1].toFixed(1)} ms`;
    document.getElementById("extra-stats").textContent =
      `${at(0.5).toFixed(1)} / ${at(0.95).toFixed(1)} ms`;
    document.getElementById("extra-count").textContent = `${sorted.length} notes`;
  }

  // ---------------------------------------------------------------- the session
  document.getElementById("save").addEventListener("click", async (event) => {
    const button = event.currentTarget;
    const saved = document.getElementById("saved");
    button.disabled = true;
    saved.textContent = "saving…";
    try {
      const response = await fetch("save", { method: "POST" });
      if (!response.ok) throw new Error(`the server answered ${response.status}`);
      const paths = await response.json();
      live.saved = paths;
      saved.textContent = `Saved: ${paths.midi} (the notes) and ${paths.pose} (the motion), listed in ${paths.takes}.`;
    } catch (error) {
      saved.textContent = `Not saved: ${error.message}.`;
    } finally {
      button.disabled = false;
    }
  });
  document.getElementById("restart").addEventListener("click", () =>
    fetch("restart", { method: "POST" }),
  );

  async function start() {
    const response = await fetch("config.json");
    live.config = await response.json();
    canvas.width = live.config.width;
    canvas.height = live.config.height;
    const pictureKeys = live.config.keys.length > 0;
    document.getElementById("picture-keys").hidden = !pictureKeys;
    document.getElementById("no-picture-keys").hidden = pictureKeys;
    const { delay_frames: delay, fps, tau_frames: tau, smoothing_frames: smoothing } = live.config;
    document.getElementById("model-delay").textContent = `${((1000 * delay) / fps).toFixed(0)} ms`;
    document.getElementById("model-delay-detail").textContent =
      `${delay} frames: tau ${tau} + half the ${smoothing}-frame smoothing`;
    const sources = [];
    if (live.config.sources.file) sources.push(`the file ${live.config.sources.file} plays in real time`);
    if (live.config.sources.port) sources.push(`the server's MIDI port ${live.config.sources.port} plays`);
    if (live.config.metronome) {
      const m = live.config.metronome;
      sources.push(`a metronome at ${m.bpm} beats a minute, ${m.beats_per_bar} a bar, gives the beats (the dot at the top right; a click with sound on)`);
    } else {
      sources.push("no metronome: the model runs without beat features");
    }
    document.getElementById("sources").textContent = `Also: ${sources.join("; ")}.`;
    background = new Image();
    background.onload = () => {
      live.dirty = true;
    };
    background.src = "background.png";
    if (navigator.requestMIDIAccess) {
      navigator.requestMIDIAccess().then(listenMidi, () => {});
    }
    connect();
    requestAnimationFrame(draw);
  }
  start();
})();
