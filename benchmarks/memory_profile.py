"""Where `specdenoise denoise` spends its memory: resident MB at each step and the peak.

Runs the CLI in this process with the given arguments, samples VmRSS every 50 ms and
marks entry and exit of each step (read, OIDN, SRd's input, SRd's tiles, compose, write).

    .venv/bin/python benchmarks/memory_profile.py -v denoise --color frame_4k.exr \
        --model results/models/srd/srd.onnx --method final --out /tmp/out.exr
"""

import sys
import threading
import time

import specdenoise.denoise as cli
from specdenoise import infer
from specdenoise.__main__ import main
from specdenoise.denoise import resident_mb

marks: list[tuple[str, float]] = []


def marked(module, name: str) -> None:
    original = getattr(module, name)

    def wrapper(*args, **kwargs):
        marks.append((f"> {name}", resident_mb()))
        result = original(*args, **kwargs)
        marks.append((f"< {name}", resident_mb()))
        return result

    setattr(module, name, wrapper)


def run(argv: list[str]) -> None:
    for module, name in [
        (cli, "read_inputs"),
        (cli, "denoise_oidn"),
        (infer, "NetworkInput"),
        (infer, "tiled"),
        (cli, "compose"),
        (cli, "write_outputs"),
    ]:
        marked(module, name)
    peak, done = [0.0, "start"], threading.Event()

    def sample():
        while not done.is_set():
            now = resident_mb()
            if now > peak[0]:
                peak[:] = [now, marks[-1][0] if marks else "start"]
            time.sleep(0.05)

    sampler = threading.Thread(target=sample, daemon=True)
    sampler.start()
    main(argv)
    done.set()
    for name, mb in marks:
        print(f"{name:18s} {mb:7.0f} MB")
    print(
        f"peak {peak[0]:.0f} MB (sampled) during '{peak[1]}'; VmHWM {resident_mb('VmHWM'):.0f} MB"
    )


if __name__ == "__main__":
    run(sys.argv[1:])
