"""``pff catalogue``."""

from __future__ import annotations

import json
import sys
from pathlib import Path

from ..argtypes import SEED, TRIALS
from ..core.devices import DEFAULT_DEVICE
from ..core.planning.registry import FAMILIES
from .common import add_cluster_options


def add_parser(sub):
    """The ``catalogue`` subcommand and its arguments."""
    s = sub.add_parser(
        "catalogue",
        help="plan and verify a catalogue of parts (on Dask workers); resumable",
        description="PARTS: 'library' (every library part), a folder of part files, or a "
        "YAML catalogue like config/parts.yaml.  One strategy JSON per part and results.jsonl "
        "(one line per part as it finishes) go to --output; a rerun skips finished parts.",
    )
    s.add_argument("parts")
    s.add_argument("--device", default=DEFAULT_DEVICE, help="device profile")
    s.add_argument("--family", default="auto",
                   choices=["auto", *(f for f in FAMILIES if f != "batch")])  # one part each
    s.add_argument("--trials", type=TRIALS, default=200, help="verification starts per part")
    s.add_argument("--seed", type=SEED, default=0)
    s.add_argument("--output", default="pff_catalogue", help="output folder")
    add_cluster_options(s)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=run)
    return s


def run(args):
    from tqdm import tqdm

    from ..core.scale.catalogue import RESULTS, catalogue_entries, finished, run_catalogue, summary
    from ..core.scale.distributed import work_executor

    entries = catalogue_entries(args.parts)
    device = args.device
    options = {"trials": args.trials, "seed": args.seed}
    done, warnings = finished(args.output)  # read once, not once per part
    for w in warnings:
        print(f"pff catalogue: warning: {w}", file=sys.stderr)
    with work_executor(args.jobs, args.scheduler, args.connect_timeout) as executor:
        bar = tqdm(total=len(entries), desc="catalogue", unit="part", disable=args.json)
        bar.update(sum(e.name in done for e in entries))

        def progress(line):
            bar.update(1)
            bar.set_postfix_str(f"{line['part']}: {line['status']}")

        try:
            lines = run_catalogue(entries, args.output, device, args.family, options,
                                  executor, progress, done)
        finally:
            bar.close()
    count = summary(lines)
    results = str(Path(args.output) / RESULTS)
    if args.json:
        print(json.dumps({"parts": count["parts"], "planned": count["planned"],
                          "refused": count["refused"] + count["failed"], "results": results}))
        return 0
    print(f"{'part':<16} {'status':<8} {'family':<9} {'steps':>5} {'duration s':>10} "
          f"{'verified':>8} {'time s':>7}")
    for line in lines:
        rate = line.get("verification_rate")
        print(f"{line['part']:<16} {line['status']:<8} {line.get('family', ''):<9} "
              f"{line.get('steps', ''):>5} {line.get('total_duration', float('nan')):>10.2f} "
              f"{'' if rate is None else f'{rate:.1%}':>8} "
              f"{line.get('planning_time_s', float('nan')):>7.1f}")
        if line["status"] != "planned":
            print(f"  {line['reason'][:200]}")
    print(f"{count['planned']} planned, {count['refused']} refused, {count['failed']} failed "
          f"of {count['parts']}; results in {results}")
    return 0
