"""Entry point: `python -m benchmarks [--repeats N] [--probes N] [--soak N] [--eval-episodes N]
[--only SECTIONS] [--out PATH]` (see `--help`); the report goes to results/BENCHMARKS.md under
the current directory unless --out."""

from .run import main

main()
