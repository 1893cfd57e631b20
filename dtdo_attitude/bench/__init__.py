"""Benchmarks: each writes its figures as ``benchmarks/<name>.json`` and ``docs/<name>.md``."""

import json
import math
import os


def wilson(successes, trials, z=1.959963984540054):
    """Return the Wilson score interval (low, high) of a success rate (95% by default)."""
    if trials == 0:
        return (0.0, 1.0)
    p = successes / trials
    den = 1.0 + z * z / trials
    centre = (p + z * z / (2 * trials)) / den
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / den
    return (max(0.0, centre - half), min(1.0, centre + half))


def write_figures(root, name, results, markdown, sort_keys=False):
    """Write ``results`` to ``benchmarks/<name>.json`` and ``markdown`` to ``docs/<name>.md``."""
    for folder in ('benchmarks', 'docs'):
        os.makedirs(os.path.join(root, folder), exist_ok=True)
    with open(os.path.join(root, 'benchmarks', f'{name}.json'), 'w', encoding='utf-8') as fh:
        json.dump(results, fh, indent=1, sort_keys=sort_keys)
    with open(os.path.join(root, 'docs', f'{name}.md'), 'w', encoding='utf-8') as fh:
        fh.write(markdown)


__all__ = ['wilson', 'write_figures']
