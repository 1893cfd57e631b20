"""Benchmarks: each writes its figures as ``benchmarks/<name>.json`` and ``docs/<name>.md``."""

import json
import os


def write_figures(root, name, results, markdown, sort_keys=False):
    """Write ``results`` to ``benchmarks/<name>.json`` and ``markdown`` to ``docs/<name>.md``."""
    for folder in ('benchmarks', 'docs'):
        os.makedirs(os.path.join(root, folder), exist_ok=True)
    with open(os.path.join(root, 'benchmarks', f'{name}.json'), 'w', encoding='utf-8') as fh:
        json.dump(results, fh, indent=1, sort_keys=sort_keys)
    with open(os.path.join(root, 'docs', f'{name}.md'), 'w', encoding='utf-8') as fh:
        fh.write(markdown)


__all__ = ['write_figures']
