"""The rightmost regular eigenvalues of waves of a `petsccell continue` branch file at another
shift: `travelling.spectrum` (shift-invert Arnoldi, Ritz residual test 1e-6) at the shifts given
(one Arnoldi per shift, the union; it prints the number of converged Ritz values per shift),
to find eigenvalues far right of the default sigma = 0.05 (which returns those nearest it).
Steady states of the branch file, their linearization; 1 rank.

    OMP_NUM_THREADS=1 .venv/bin/python runs/travelling/eig_sigma.py BRANCH.h5 I[,J,...] SIGMA[,SIGMA2,...] -- OPTIONS...

(OPTIONS: those of the branch, e.g. -options_file options/cell2d.opts -cell_Nr 16 -cell_Nphi 32)."""
from petsccell import study

study.init()
from petsccell.studies import travelling_eig_sigma  # noqa: E402

if __name__ == "__main__":
    travelling_eig_sigma.main()
