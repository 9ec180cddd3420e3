import os
import pathlib
import subprocess
import sys

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def repo() -> pathlib.Path:
    return REPO


@pytest.fixture(scope="session")
def venv_env() -> dict:
    """Environment for subprocesses: the project's venv first on PATH."""
    env = dict(os.environ)
    env["PATH"] = f"{REPO / '.venv' / 'bin'}{os.pathsep}{env.get('PATH', '')}"
    return env


def snakemake_command(workdir, *args, configfile=None) -> list[str]:
    """The one Snakemake command line of the tests: this repository's Snakefile (unless
    ``args`` name another with -s), run in ``workdir`` (its results/ and .snakemake/),
    with the venv's Python."""
    cmd = [sys.executable, "-m", "snakemake", "--directory", str(workdir)]
    if "-s" not in args:  # a test's own Snakefile comes with its -s
        cmd += ["-s", str(REPO / "Snakefile")]
    if configfile:
        cmd += ["--configfile", str(configfile)]
    return [*cmd, *args]


@pytest.fixture(scope="session")
def snakemake_cmd():
    """:func:`snakemake_command`, for tests that start Snakemake themselves."""
    return snakemake_command


@pytest.fixture(scope="session")
def run_snakemake(venv_env):
    """Run Snakemake to completion: ``run_snakemake(workdir, *args, configfile=…, check=…)``
    returns the CompletedProcess; with ``check`` a failure shows the end of its output."""

    def run(workdir, *args, configfile=None, check=True, timeout=900):
        proc = subprocess.run(
            snakemake_command(workdir, *args, configfile=configfile),
            capture_output=True,
            text=True,
            env=venv_env,
            stdin=subprocess.DEVNULL,
            timeout=timeout,
            check=False,
        )
        if check and proc.returncode != 0:
            raise AssertionError(f"snakemake failed:\n{proc.stdout[-4000:]}\n{proc.stderr[-4000:]}")
        return proc

    return run


@pytest.fixture(scope="session")
def fresh_python(venv_env):
    """Run Python ``code`` in a fresh interpreter (nothing imported yet); return its
    CompletedProcess (stdout, stderr, returncode)."""

    def run(code: str) -> subprocess.CompletedProcess:
        return subprocess.run(
            [sys.executable, "-c", code],
            check=False,
            capture_output=True,
            text=True,
            env=venv_env,
            timeout=300,
        )

    return run


@pytest.fixture(scope="session")
def cli_loads_torch(fresh_python):
    """Run `specdenoise ARGV...` in a fresh Python; return (exit code, whether torch got loaded)."""

    def run(argv: list[str]) -> tuple[int, bool]:
        done = fresh_python(
            "import sys; from specdenoise.__main__ import main; "
            f"rc = main({argv!r}); print('TORCH' if 'torch' in sys.modules else 'NO-TORCH', rc)"
        )
        words = done.stdout.split()
        assert len(words) >= 2, done.stderr[-2000:]
        return int(words[-1]), words[-2] == "TORCH"

    return run


def export_untrained(
    folder: pathlib.Path, train_cfg: dict, spp: int = 1, extra_spp: tuple[int, ...] = ()
) -> pathlib.Path:
    """An untrained SRd model of ``train_cfg``'s design, exported through the SRd stage's
    own API into ``folder``/srd.onnx. Its gate gets random weights: at zero it would
    return an almost constant blend, and SRd, OIDN and Final could hardly be told apart."""
    import torch

    from specdenoise.export import export
    from specdenoise.model import build_model
    from specdenoise.train import run_config, save_model

    extra = [(s, "view") for s in extra_spp]  # the sample counts it is "trained" on
    cfg = run_config(train_cfg, 0, spp, 1, ["view"] if extra else [], extra_inputs=extra)
    torch.manual_seed(0)
    model = build_model(cfg["architecture"])
    torch.nn.init.normal_(model.output.weight, std=0.05)
    save_model(folder, model, cfg)
    export(folder, folder / "srd.onnx")
    return folder / "srd.onnx"


@pytest.fixture(scope="session")
def untrained_srd(tmp_path_factory):
    """An untrained SRd model of the default design (:func:`export_untrained`)."""
    return export_untrained(tmp_path_factory.mktemp("model"), {})


@pytest.fixture(scope="session")
def untrained_srd_told_spp(tmp_path_factory):
    """An untrained SRd model told the sample count (gated_spp), "trained" at 16, 64 and
    1024 spp."""
    folder = tmp_path_factory.mktemp("model_spp")
    return export_untrained(folder, {"design": "gated_spp"}, 64, (16, 1024))


@pytest.fixture
def planted_bug_dielectric():
    """Registers, in the current Mitsuba variant, ``planted_bug_dielectric``: the dispersive
    glass with the classic bug planted (the hero scaled by the lane count at every
    refraction, no collapse asked of the integrator). Returns the plugin's type name."""
    import mitsuba as mi

    from specdenoise.plugins.dispersive import DispersiveDielectric

    class PlantedBug(DispersiveDielectric):
        def refraction_gain(self, lanes):
            return float(lanes)

        def collapses_to_hero(self):
            return False

    mi.register_bsdf("planted_bug_dielectric", lambda props: PlantedBug(props))
    return "planted_bug_dielectric"


@pytest.fixture
def cli_exit():
    """Run ``specdenoise`` in-process: (exit code, whether argparse refused the command
    line, which raises SystemExit, rather than the stage returning its code)."""
    from specdenoise.__main__ import main

    def run(argv: list[str]) -> tuple[int, bool]:
        try:
            return main(argv), False
        except SystemExit as refused:
            return refused.code, True

    return run
