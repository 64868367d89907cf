"""Coverage-guided fuzzing of the frame decoder with atheris.

Every input becomes one frame (an arbitration id and bytes: any id, a catalog id with any
length, or a catalog id of the right length with a valid CRC so the payload reaches the
compiled unpack) handed to one long-lived :class:`bus.codec.FrameDecoder`; decoded ``sensors``
frames drive a :class:`flight_computer.law.ControlLaw`.  The property is
:func:`tests.decoder_property.check_decode`; a violation is counted as a crash (the first
ones are kept with their input) and the run goes on.  Prints one JSON object on stdout::

    python -m bench.fuzz_codec [--runs 1000000] [--seed 1]

Needs the optional extra ``fuzz`` (``pip install -e '.[fuzz]'``: atheris).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time

NOT_REJECTS = ("received", "accepted", "lost", "saturated")
"""The decoder counters that are not rejections (every other one is)."""


class Harness:
    """The fuzz target and its tallies."""

    def __init__(self, runs: int) -> None:
        from bus.catalog import Catalog
        from bus.codec import FrameDecoder, frame_crc
        from config import load_config
        from flight_computer.law import ControlLaw
        from flight_computer.lqr_design import design_controller

        cfg = load_config()
        self.catalog = Catalog.from_config(cfg.bus)
        self.decoder = FrameDecoder(self.catalog)
        self.law = ControlLaw(design_controller(cfg), cfg.controller.law)
        self.frames = list(self.catalog.frames.values())
        self.frame_crc = frame_crc
        self.inputs = 0
        self.law_steps = 0
        self.crashes = 0
        self.examples: list[dict] = []
        self.runs = runs
        self.started = time.monotonic()

    def frame_of(self, data: bytes) -> tuple[int, bytes]:
        """Map fuzzer bytes to (arbitration id, frame data)."""
        import atheris

        fdp = atheris.FuzzedDataProvider(data)
        mode = fdp.ConsumeIntInRange(0, 3)
        if mode == 0:  # any id, any bytes
            return fdp.ConsumeIntInRange(-(2**31), 2**31), fdp.ConsumeBytes(72)
        spec = self.frames[fdp.ConsumeIntInRange(0, len(self.frames) - 1)]
        if mode == 1:  # a catalog id, any length
            return spec.frame_id, fdp.ConsumeBytes(72)
        body = fdp.ConsumeBytes(spec.length - 1).ljust(spec.length - 1, b"\0")
        if mode == 2:  # right length, CRC as it comes
            return spec.frame_id, bytes((fdp.ConsumeIntInRange(0, 255),)) + body
        return spec.frame_id, bytes((self.frame_crc(spec.frame_id, b"\0" + body),)) + body

    def __call__(self, data: bytes) -> None:
        from tests.decoder_property import PropertyViolation, check_decode

        arbitration_id, frame = self.frame_of(data)
        self.inputs += 1
        try:
            outcome = check_decode(self.decoder, arbitration_id, frame, law=self.law)
        except PropertyViolation as exc:
            self.crashes += 1
            if len(self.examples) < 10:
                self.examples.append({"id": arbitration_id, "data": frame.hex(),
                                      "error": str(exc)})
            return
        if outcome.command is not None:
            self.law_steps += 1
        if self.inputs == self.runs:  # libFuzzer then exits the process without Python's atexit
            self.finish()

    def finish(self) -> None:
        """Print the JSON report; exit 1 if any input broke the property."""
        figures = self.report()
        sys.stdout.write(json.dumps(figures, indent=2) + "\n")
        sys.stdout.flush()
        os._exit(1 if figures["crashes"] else 0)

    def report(self) -> dict:
        """The run's figures (decoder counters summed over frame types)."""
        from bus.codec import STAT_KEYS

        totals = {key: self.decoder.total(key) for key in STAT_KEYS}
        reject_keys = [key for key in STAT_KEYS if key not in NOT_REJECTS]
        return {
            "inputs": self.inputs,
            "accepted": totals["accepted"],
            "rejects": sum(totals[k] for k in reject_keys),
            "rejects_by_kind": {k: totals[k] for k in reject_keys},
            "lost_counted": totals["lost"],
            "unaccounted": self.inputs - totals["received"],
            "law_steps": self.law_steps,
            "law_held_steps": self.law.held_steps,
            "crashes": self.crashes,
            "crash_examples": self.examples,
            "wall_s": round(time.monotonic() - self.started, 1),
        }


def main(argv: list[str] | None = None) -> int:
    """Run atheris for ``--runs`` inputs and print the JSON report (exit 1 on any crash)."""
    parser = argparse.ArgumentParser(prog="python -m bench.fuzz_codec", description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--runs", type=int, default=1_000_000, help="inputs (default 10^6)")
    parser.add_argument("--seed", type=int, default=1, help="libFuzzer seed (default 1)")
    parser.add_argument("--no-instrument", action="store_true",
                        help="no coverage instrumentation of bus.codec/bus.catalog (faster, "
                             "blind)")
    args = parser.parse_args(argv)
    try:
        import atheris
    except ImportError:
        print(json.dumps({"error": "atheris is not installed: pip install -e '.[fuzz]'"}))
        return 2
    if not args.no_instrument:
        instrumented = ["bus.codec", "bus.catalog", "tests.decoder_property"]
        with atheris.instrument_imports(include=instrumented):
            import bus.catalog  # noqa: F401
            import bus.codec  # noqa: F401
            import tests.decoder_property  # noqa: F401
    harness = Harness(args.runs)
    atheris.Setup([sys.argv[0], f"-runs={args.runs + 10}", f"-seed={args.seed}",
                   "-max_len=96", "-print_final_stats=1"], harness)
    atheris.Fuzz()
    harness.finish()  # only if libFuzzer ran fewer inputs than asked
    return 0


if __name__ == "__main__":
    sys.exit(main())
