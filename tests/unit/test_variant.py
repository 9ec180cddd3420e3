import subprocess
import sys

import pytest

from specdenoise import variant


def test_finds_a_new_enough_libllvm():
    lib = variant.find_libllvm()
    assert lib is not None, (
        "this machine should have libLLVM >= 16 (scripts/setup.sh installs libllvm19)"
    )
    assert variant._llvm_major(lib) >= variant.MIN_LLVM


def test_llvm_15_is_not_accepted(monkeypatch, tmp_path):
    monkeypatch.delenv("DRJIT_LIBLLVM_PATH", raising=False)
    (tmp_path / "libLLVM-15.so.1").write_text("")
    monkeypatch.setattr(variant, "LLVM_GLOBS", (str(tmp_path / "libLLVM*.so*"),))
    assert variant.find_libllvm() is None
    (tmp_path / "libLLVM.so.19.1").write_text("")
    assert variant.find_libllvm() == str(tmp_path / "libLLVM.so.19.1")


def test_missing_libllvm_without_fallback_is_a_clear_error(monkeypatch):
    monkeypatch.setattr(variant, "find_libllvm", lambda: None)
    with pytest.raises(variant.VariantError, match="apt-get install -y libllvm19"):
        variant.set_variant("llvm_ad_spectral", fallback=False)


def test_missing_libllvm_falls_back_to_scalar_with_warning():
    # In a fresh process: the variant is process-global state.
    code = (
        "import warnings, specdenoise.variant as v\n"
        "v.find_libllvm = lambda: None\n"
        "with warnings.catch_warnings(record=True) as w:\n"
        "    warnings.simplefilter('always')\n"
        "    print(v.set_variant('llvm_ad_spectral'))\n"
        "    print(w[0].message)\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.splitlines()[0] == "scalar_spectral"
    assert "libllvm19" in out and "slow" in out
