"""Run a TeachingBot sweep (or study) on a SLURM cluster through dask-jobqueue.

On the cluster's login node, in a checkout with its .venv set up (`make setup data`) on a file
system the compute nodes also see:

    .venv/bin/pip install 'teachingbot[cluster]'      # or: pip install -e '.[cluster]'
    .venv/bin/python docs/examples/slurm_sweep.py protocols/sweeps/consistency.toml \
        --out runs/consistency --queue work --account mylab --workers 20

Each SLURM job is one Dask worker with one thread (one session at a time, one BLAS thread);
`--print-job-script` shows the batch script without submitting anything. The sweep's output is
written by this process (the client): the workers only need the package and the character data.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]


def make_cluster(args):
    from dask_jobqueue import SLURMCluster

    venv = Path(args.venv).resolve()
    data = Path(args.data).resolve()
    return SLURMCluster(
        queue=args.queue,
        account=args.account,
        cores=1,                      # one thread per worker: one session at a time
        processes=1,
        memory=args.memory,           # a paper-protocol session needs well under 1 GB
        walltime=args.walltime,
        python=str(venv / "bin" / "python"),
        job_script_prologue=[
            "export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1",
            f"export TB_CHARACTER_DATA={data}",
        ],
        scheduler_options={"dashboard_address": args.dashboard},
    )


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("spec", help="sweep spec (TOML)")
    ap.add_argument("--out", required=True, help="output folder of the sweep")
    ap.add_argument("--queue", default="work", help="SLURM partition")
    ap.add_argument("--account", default=None, help="SLURM account")
    ap.add_argument("--workers", type=int, default=10, help="SLURM jobs (Dask workers)")
    ap.add_argument("--memory", default="2GB", help="memory per worker job")
    ap.add_argument("--walltime", default="04:00:00", help="time limit per worker job")
    ap.add_argument("--venv", default=str(ROOT / ".venv"), help="the project's virtualenv")
    ap.add_argument("--data", default=str(ROOT / ".cache" / "hanzi-writer-data-2.0.1.tgz"),
                    help="character data the workers read")
    ap.add_argument("--dashboard", default=":8787", help="scheduler dashboard address")
    ap.add_argument("--print-job-script", action="store_true",
                    help="print the SLURM batch script and exit (submits nothing)")
    args = ap.parse_args(argv)
    cluster = make_cluster(args)
    try:
        if args.print_job_script:
            print(cluster.job_script())
            return 0
        cluster.scale(jobs=args.workers)  # workers join as SLURM starts the jobs
        tb = Path(args.venv).resolve() / "bin" / "tb"
        return subprocess.call([str(tb), "sweep", args.spec, "--out", args.out,
                                "--scheduler", cluster.scheduler_address],
                               env={**os.environ, "TB_CHARACTER_DATA": str(Path(args.data))})
    finally:
        cluster.close()


if __name__ == "__main__":
    sys.exit(main())
