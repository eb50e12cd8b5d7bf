"""The figures committed under runs/ by `make run` (= run-1d) and `make run-2d` carry the run
id of the configuration those targets run today, so that on a fresh clone the targets may
replace them (the output policy refuses a file of another configuration).  Fails when a
change of the parameters (a new option, another default) changes the configuration: then
regenerate them with the target and `-cell_overwrite`."""
import os
import subprocess
import sys

import pytest

from helpers import ROOT
from petsccell import files

TARGETS = [  # (options file, output of the target, figures it writes and that are committed)
    ("options/simplified.opts", "runs/simplified.h5", ["runs/simplified.png"]),
    ("options/cell2d.opts", "runs/cell2d.h5", ["runs/cell2d.png", "runs/cell2d.gif", "runs/cell2d_trajectory.png"]),
]

# the run id as the CLI computes it, in a process of its own (no test options in its database)
RUN_ID = """
import sys
from petsccell import files, params, study
opts, out = sys.argv[1:3]
with study.petsc_options(opts):
    P = params.from_options_file(opts, ["-cell_output", out, "-cell_plot"])
    print(files.config_hash(files.run_config(P, "run")))
"""


@pytest.mark.parametrize("opts,out,figures", TARGETS)
def test_committed_figures_belong_to_the_targets_run(opts, out, figures, tmp_path):
    env = {k: v for k, v in os.environ.items()
           if k != "PETSC_OPTIONS" and not k.startswith(("OMPI_", "PMIX_", "PMI_"))}
    script = tmp_path / "run_id.py"          # a script, not -c: PETSc reads the command line
    script.write_text(RUN_ID)
    r = subprocess.run([sys.executable, str(script), opts, out], capture_output=True, text=True, cwd=ROOT,
                       env=env, timeout=120)
    assert r.returncode == 0, r.stderr
    rid = r.stdout.split()[-1]
    for fig in figures:
        mine, frid = files.file_owner(os.path.join(ROOT, fig))
        assert mine and frid == rid, (f"{fig} was written by another configuration than `make` runs today: "
                                      f"regenerate it (see the module docstring)")
