"""The command line: one line on stderr and exit code 2 for a user mistake; info and convert work."""
from __future__ import annotations

import subprocess
import sys

import pytest

from febkit.cli import main
from test_errors import BASE


def run(*args):
    p = subprocess.run([sys.executable, "-m", "febkit.cli", *args], capture_output=True, text=True)
    return p.returncode, p.stdout, p.stderr


@pytest.fixture
def model_file(tmp_path):
    f = tmp_path / "cube.feb"
    f.write_text(BASE, encoding="latin-1")
    return f


def test_info(model_file, capsys):
    assert main(["info", str(model_file)]) == 0
    out = capsys.readouterr().out
    assert "spec version: 4.0" in out and "nodes: 8" in out and "hex8: 1" in out
    assert "mat1: neo-Hookean (E=1, v=0.3)" in out
    assert "bc prescribed displacement [pull] on node_set=top" in out


def test_convert_roundtrip(model_file, tmp_path):
    import febkit
    out = tmp_path / "out.feb"
    assert main(["convert", str(model_file), str(out)]) == 0
    assert febkit.read(out).to_model() == febkit.read(model_file).to_model()


def test_convert_refuses_to_overwrite_input(model_file, capsys):
    before = model_file.read_bytes()
    assert main(["convert", str(model_file), str(model_file)]) == 2
    assert "refusing to overwrite" in capsys.readouterr().err
    assert model_file.read_bytes() == before


def test_bad_file_one_line_exit_2(tmp_path):
    f = tmp_path / "bad.feb"
    f.write_text(BASE.replace('type="neo-Hookean"', 'type="neo-Hooken"'), encoding="latin-1")
    rc, out, err = run("info", str(f))
    assert rc == 2
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert f"{f}:10:" in lines[0] and "unknown material type 'neo-Hooken'" in lines[0]
    assert "Traceback" not in err


def test_bad_option_exit_2():
    rc, out, err = run("info")
    assert rc == 2 and len(err.strip().splitlines()) == 1


def test_missing_file_exit_2():
    rc, out, err = run("info", "/no/such/model.feb")
    assert rc == 2 and err.strip() == "febkit: error: /no/such/model.feb: file not found"


def test_solve_writes_log_plot_and_vtu_next_to_input(tmp_path, capsys):
    from cube_models import cube

    from febkit.febio.xplt import read_xplt
    f = tmp_path / "cube.feb"
    f.write_text(cube("Mooney-Rivlin", dict(c1=1, c2=0.1, k=100), 0.3, steps=4))
    assert main(["solve", str(f), "--silent", "--vtu", str(tmp_path / "cube.pvd")]) == 0
    log = (tmp_path / "cube.log").read_text()
    assert "N O R M A L   T E R M I N A T I O N" in log
    assert log.count("------- converged at time") == 4
    pf = read_xplt(tmp_path / "cube.xplt")
    assert len(pf.times) == 5 and pf.times[-1] == 1.0
    assert abs(pf.nodal("displacement")[1, 0] - 0.3) < 1e-6
    assert (tmp_path / "cube.pvd").exists() and (tmp_path / "cube_0004.vtu").exists()


def test_command_line_does_not_load_the_fitting_stack():
    # the parser lists `febkit fit`, whose package loads scipy.optimize and scipy.stats
    # (0.5–0.8 s) only when a fitting name is first used, not for `febkit solve`
    code = ("import sys, febkit.cli as c; c.build_parser(); "
            "print(sorted(m for m in ('scipy.optimize', 'scipy.stats', 'febkit.fit.fitting') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_fit_package_names_load_on_first_use():
    import febkit.fit as fit_pkg
    from febkit.fit import THESIS_TABLE_2_1, fit, presets
    from febkit.fit.fitting import fit as fit_fn
    assert fit is fit_fn and presets.THESIS_TABLE_2_1 is THESIS_TABLE_2_1
    assert set(fit_pkg.__all__) <= set(dir(fit_pkg))
    with pytest.raises(AttributeError, match="no attribute 'nonesuch'"):
        fit_pkg.nonesuch
