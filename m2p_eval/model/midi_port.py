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


def pending_notes(port):
    """The note messages a mido input port has waiting, as ("on" | "off", pitch, velocity)."""
    for message in port.iter_pending():
        if message.type == "note_on" and message.velocity > 0:
            yield "on", message.note, message.velocity
        elif message.type in ("note_off", "note_on"):
            yield "off", message.note, 0


def open_port(name: str):
    """A MIDI input port by name (python-rtmidi through mido); ``"list"`` prints the ports and
    gives None. One sentence when there is no backend or no such port."""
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
    port = open_port(port_name)
    if port is None:
        return 0
    generator = OnlineGenerator(checkpoint)
    out = sys.stdout if output == "-" else open(output, "w", encoding="utf-8")  # noqa: SIM115
    started = time.monotonic()
    try:
        out.write("frame," + ",".join(POSE_COLUMNS) + "\n")
        while True:
            now = time.monotonic() - started
            for kind, pitch, _ in pending_notes(port):
                if kind == "on":
                    generator.note_on(pitch, now)
                else:
                    generator.note_off(pitch, now)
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
