"""Live generation from a MIDI input port (a keyboard), through mido's python-rtmidi backend.

Beats are not known ahead from a live player, so only checkpoints without the metric branch
(the authors' network, or one trained with ``--no-beat``) run live. Rows are written as they are
made, until Ctrl-C.
"""

from __future__ import annotations

import sys
import time

from m2p_eval.errors import InputError
from m2p_eval.model.checkpoint import Checkpoint
from m2p_eval.model.online import OnlineGenerator
from m2p_eval.pose.joints import POSE_COLUMNS


def _open_port(name: str):
    try:
        import mido

        names = mido.get_input_names()
    except Exception as error:  # noqa: BLE001 - the backend raises ImportError or its own errors
        raise InputError(
            "live MIDI input needs the python-rtmidi backend and a MIDI system "
            f"(pip install 'm2p-eval[live]'); it failed with: {error}."
        ) from None
    if name == "list":
        print("MIDI input ports:", ", ".join(names) if names else "none found")
        return None
    if name not in names:
        raise InputError(
            f"no MIDI input port named {name!r}; ports found: {', '.join(names) if names else 'none'}."
        )
    return mido.open_input(name)


def run_live(checkpoint: Checkpoint, port_name: str, output: str, normalized: bool) -> int:
    if checkpoint.config.use_beats:
        raise InputError(
            "this checkpoint uses beat features, which a live input cannot give ahead; "
            "use a checkpoint trained with --no-beat, or the authors' network."
        )
    port = _open_port(port_name)
    if port is None:
        return 0
    generator = OnlineGenerator(checkpoint)
    out = sys.stdout if output == "-" else open(output, "w", encoding="utf-8")  # noqa: SIM115
    started = time.monotonic()
    try:
        out.write("frame," + ",".join(POSE_COLUMNS) + "\n")
        while True:
            now = time.monotonic() - started
            for message in port.iter_pending():
                if message.type == "note_on" and message.velocity > 0:
                    generator.note_on(message.note, now)
                elif message.type in ("note_off", "note_on"):
                    generator.note_off(message.note, now)
            for pose in generator.advance(now):
                values = pose.normalized if normalized else pose.pixels.reshape(-1)
                out.write(f"{pose.frame}," + ",".join(f"{float(v):.3f}" for v in values) + "\n")
                out.flush()
            time.sleep(0.002)
    except KeyboardInterrupt:
        return 0
    finally:
        port.close()
        if out is not sys.stdout:
            out.close()
