"""The public API (issue 24): every documented name resolves, lazily, without torch."""

import subprocess
import sys

import jacquard_cl_gen as jcl


def test_every_exported_name_resolves_and_is_listed():
    for name in jcl.__all__:
        assert getattr(jcl, name) is not None, name
        assert name in dir(jcl)
    for name in (
        "build",
        "verify",
        "score_predictions",
        "write_predictions",
        "load_recipe",
        "Split",
        "Sample",
        "load",
    ):
        assert name in jcl.__all__


def test_the_main_job_is_the_pipeline_function():
    from jacquard_cl_gen.builder import build, verify

    assert jcl.build is build and jcl.verify is verify.verify


def test_import_is_cheap_and_torch_free():
    code = (
        "import sys, jacquard_cl_gen as j; [getattr(j, n) for n in j.__all__]; "
        "print(sorted(m for m in ('torch', 'matplotlib', 'avalanche') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_old_pipeline_import_still_works_warns_and_leaves_build_the_function():
    code = (
        "import jacquard_cl_gen as j; from jacquard_cl_gen.builder import build as b; "
        "assert j.build is b; "
        "from jacquard_cl_gen.build import build, BuildResult; import jacquard_cl_gen.build; "
        "assert build is b and j.build is b, j.build; print('ok')"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "ok"
    assert "FutureWarning: the module jacquard_cl_gen.build is deprecated" in out.stderr
