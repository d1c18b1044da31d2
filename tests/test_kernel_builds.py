"""Every kernel builds with an empty log, for every configuration the renderer can ask for,
on the host's CPU and (where PoCL can be told) on a CPU of the other vector width."""

import json
import os
import re
import subprocess
import sys
import textwrap

import pyopencl as cl
import pytest

from aic_cl import kernel_builds, opencl
from aic_cl.errors import KernelBuildError


_CHILD = ("import json, sys\n"
          "from aic_cl import kernel_builds\n"
          "builds = [(s, tuple(f)) for s, f in json.load(sys.stdin)]\n"
          "print(json.dumps(kernel_builds.check_builds(None, builds)))\n")


def _check_builds(ctx, builds):
    """check_builds, half of the builds in a child process at the same time on a machine with
    two cores or more (PoCL's compiler is single-threaded; the logs are the same either way)."""
    if (os.cpu_count() or 1) < 2 or len(builds) < 8:
        return kernel_builds.check_builds(ctx, builds)
    child = subprocess.Popen([sys.executable, "-c", _CHILD], stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    child.stdin.write(json.dumps(builds[::2]))
    child.stdin.close()
    bad = kernel_builds.check_builds(ctx, builds[1::2])
    with child.stdout:
        out = child.stdout.read()
    assert child.wait() == 0, "the child's builds failed"
    return bad + [tuple(b) for b in json.loads(out.strip().splitlines()[-1])]


def _check(builds):
    ctx = opencl.get_context()
    assert {s for s, _ in builds} == set(kernel_builds.STEMS)
    bad = _check_builds(ctx, builds)
    assert not bad, "compiler output:\n" + "\n".join(f"cl/{s}.cl {' '.join(f)}:\n{log}" for s, f, log in bad)
    for stem, flags in builds:
        assert opencl.build_program(ctx, stem, flags).get_info(cl.program_info.NUM_KERNELS) >= 1


def test_a_covering_set_of_builds_has_an_empty_log():
    """Every kernel file, every feature set in the contribution and the sampling kernels,
    every sampler kind and the smallest and largest ``AIC_M``: the default run's share of the
    matrix (the slow test below builds it all)."""
    builds = kernel_builds.covering_builds()
    full = kernel_builds.all_builds()
    assert len(kernel_builds.vpl_feature_sets()) == 98
    sets = {opencl.flags_from_features(f) for f in kernel_builds.vpl_feature_sets()}
    assert {f for s, f in builds if s == "contrib"} == sets  # every feature set in both kernels
    assert all(any(s == "sample" and f[:len(fs)] == fs for s, f in builds) for fs in sets)

    def kinds(bs):
        return {tuple(x for x in f if x.startswith(("-DAIC_M=", "-DAIC_T=", "-DAIC_MIS"))) for s, f in bs if s == "sample"}

    ends = {f"-DAIC_M={m}" for m in (1, 3, kernel_builds.MAX_NEIGHBOURS)}
    assert {k for k in kinds(full) if k[0] in ends} == kinds(builds)  # every sampler kind at three AIC_M
    assert len(builds) < len(full) / 2 and sum(s == "sample" for s, _ in builds) < sum(s == "sample" for s, _ in full) / 4
    _check(builds)


@pytest.mark.slow
def test_every_build_has_an_empty_log():
    _check(kernel_builds.all_builds())


def test_every_stem_with_a_kernel_is_listed():
    stems = {os.path.splitext(f)[0] for f in os.listdir(opencl.cl_dir()) if f.endswith(".cl")}
    assert stems == set(kernel_builds.STEMS)


@pytest.fixture
def tmp_cl(tmp_path, monkeypatch):
    """A kernel folder of the test's own, beside the real headers."""
    real = opencl.cl_dir()
    for f in os.listdir(real):
        if f.endswith(".h"):
            with open(os.path.join(real, f), encoding="utf-8") as fh:
                (tmp_path / f).write_text(fh.read())
    monkeypatch.setattr(opencl, "cl_dir", lambda: str(tmp_path))
    return tmp_path


def test_compiler_output_is_kept_from_the_user(tmp_cl, capfd):
    """A build that warns raises no CompilerWarning (warnings are errors in this suite),
    prints nothing, and its log is readable for the build check."""
    (tmp_cl / "chatty.cl").write_text('#warning "a word from the compiler"\n__kernel void k(__global int *x) { x[0] = 1; }\n')
    ctx = opencl.get_context()
    opencl.build_program(ctx, "chatty", ("-DAIC_TEST_CHATTY=1",))
    out, err = capfd.readouterr()
    assert out == "" and err == ""
    assert "a word from the compiler" in opencl.build_log(ctx, "chatty", ("-DAIC_TEST_CHATTY=1",))
    assert kernel_builds.check_builds(ctx, [("chatty", ("-DAIC_TEST_CHATTY=1",))])


def test_a_failed_build_names_the_file_and_the_log(tmp_cl):
    (tmp_cl / "broken.cl").write_text("__kernel void k(__global int *x) { x[0] = ; }\n")
    with pytest.raises(KernelBuildError) as info:
        opencl.build_program(opencl.get_context(), "broken", ("-DAIC_TEST_BROKEN=1",))
    e = info.value
    assert e.path.endswith("broken.cl") and e.flags == ("-DAIC_TEST_BROKEN=1",)
    assert "expected expression" in e.log and "broken.cl" in str(e) and "bug of aic_cl" in str(e)
    assert e.__context__ is None  # pyopencl's error does not pickle (Dask workers send this one back)
    import pickle
    assert str(pickle.loads(pickle.dumps(e))) == str(e)


# A vector type's bytes: n lanes of the scalar (3 lanes take the room of 4).
_SCALAR = {"char": 1, "uchar": 1, "short": 2, "ushort": 2, "half": 2, "int": 4, "uint": 4, "float": 4,
           "long": 8, "ulong": 8, "double": 8}
_VECTOR = re.compile(r"\b(?:convert_|as_)?(" + "|".join(_SCALAR) + r")(2|3|4|8|16)\b")
_WIDE_LOAD = re.compile(r"\bv(?:load|store)(?:a_half)?(8|16)\b")


def wide_vectors(text: str) -> list[str]:
    """The uses of vectors wider than 16 bytes in OpenCL C source ``text`` (comments left out)."""
    code = re.sub(r"//[^\n]*|/\*.*?\*/", "", text, flags=re.S)
    hits = [m.group(0) for m in _VECTOR.finditer(code)
            if _SCALAR[m.group(1)] * (4 if m.group(2) == "3" else int(m.group(2))) > 16]
    return hits + [m.group(0) for m in _WIDE_LOAD.finditer(code)]


def test_no_vector_wider_than_16_bytes():
    """The target-independent half of the check: a vector of at most 16 bytes is passed the
    same way by every x86-64 CPU (SSE2 is the baseline), so no CPU's build can warn about a
    changed calling convention, whatever this machine's vector width."""
    assert wide_vectors("double8 s = convert_double8(x); float4 a; double2 b; uint8 c; // float16") == [
        "double8", "convert_double8", "uint8"]
    assert wide_vectors("vstore8(s, t, part); vload4(0, p); long3 q;") == ["long3", "vstore8"]
    found = {}
    for f in sorted(os.listdir(opencl.cl_dir())):
        if f.endswith((".cl", ".h")):
            with open(os.path.join(opencl.cl_dir(), f), encoding="utf-8") as fh:
                hits = wide_vectors(fh.read())
            if hits:
                found[f] = hits
    assert not found, f"vectors wider than 16 bytes: {found}"


# Builds a probe that warns exactly when the compile target lacks AVX-512 (a double8 returned
# from a function), then, when the target is the one asked for, every build of the matrix.
_OTHER_TARGET = textwrap.dedent("""
    import json, sys
    import pyopencl as cl
    from aic_cl import kernel_builds, opencl
    want_avx512 = sys.argv[1] == "1"
    check = sys.argv[2] == "1"
    ctx = opencl.get_context()
    probe = "inline double8 twice(double8 x) { return x + x; }\\n" \\
            "__kernel void k(__global double *p) { vstore8(twice(vload8(0, p)), 0, p); }\\n"
    prg = cl.Program(ctx, probe).build()
    log = prg.get_build_info(ctx.devices[0], cl.program_build_info.LOG).strip()
    avx512 = "avx512f" not in log
    bad = kernel_builds.check_builds(ctx, kernel_builds.covering_builds()) if check and avx512 == want_avx512 else None
    print(json.dumps({"avx512": avx512, "version": ctx.devices[0].platform.version,
                      "bad": None if bad is None else [[s, list(f), l] for s, f, l in bad]}))
""")


def _run_other(want_avx512: bool, env: dict, check: bool = True) -> dict:
    r = subprocess.run([sys.executable, "-W", "ignore", "-c", _OTHER_TARGET, "1" if want_avx512 else "0",
                        "1" if check else "0"],
                       capture_output=True, text=True, env={**os.environ, **env}, timeout=600)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


def test_every_build_has_an_empty_log_on_the_other_cpu_kind():
    """On an AVX-512 host the AVX2 build, and on an AVX2 host the AVX-512 build.  PoCL 3.1
    and later read the compile target from POCL_LLVM_CPU_NAME (and the kernel library from
    POCL_KERNELLIB_NAME); the probe tells whether the target really changed.  PoCL 3.0, the
    one pip installs, has no such switch: then the test is skipped, and
    test_no_vector_wider_than_16_bytes carries the check for every target."""
    host = _run_other(False, {}, check=False)  # no switch: reports the host's kind, builds nothing
    want = not host["avx512"]
    env = ({"POCL_LLVM_CPU_NAME": "skylake-avx512", "POCL_KERNELLIB_NAME": "avx512"} if want
           else {"POCL_LLVM_CPU_NAME": "haswell", "POCL_KERNELLIB_NAME": "avx2"})
    other = _run_other(want, env)
    if other["avx512"] != want:
        pytest.skip(f"{other['version']}: no switch for the compile target ({', '.join(env)} had no effect); "
                    "the 16-byte rule covers the other CPU kind")
    assert other["bad"] == [], f"compiler output for the {'AVX-512' if want else 'AVX2'} target: {other['bad']}"
