"""
No test compares a float that came out of an eigenvalue, a solve or a reduction exactly.

Such a value differs in its last digits between BLAS builds, processors and
summation orders (a repeated pole's radius came out 0.7000000124 on one machine,
0.7000000047 on another), so ``==`` on it is green only where it was recorded.
The check reads every test file (ast): a ``==`` or ``!=`` with an operand that
calls or reads one of ``SUSPECT`` is an error unless the other side is
``pytest.approx(...)``, an integer literal or a string (counts and names are exact),
or the line says why it is exact (``# exact: <reason>``).
"""

import ast
import os

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
SUSPECT = {'eig', 'eigvals', 'eigvalsh', 'solve', 'lstsq', 'inv', 'pinv', 'det', 'mean',
           'std', 'var', 'norm', 'sum', 'dot', 'matmul', 'trace', 'median', 'percentile',
           'spectral_radius', 'rms', 'radius', 'radii', 'integrals', 'expm'}


def _names(node):
    """Yield the function and attribute names an expression calls or reads."""
    for sub in ast.walk(node):
        if isinstance(sub, ast.Attribute):
            yield sub.attr
        elif isinstance(sub, ast.Name):
            yield sub.id
        elif isinstance(sub, ast.Subscript) and isinstance(sub.slice, ast.Constant) and \
                isinstance(sub.slice.value, str):
            yield sub.slice.value  # metrics['rms_error_post_fault'] reads a reduction


def _exact_side(node):
    """Tell whether an operand is compared legitimately exactly (approx, int, str, bool)."""
    if isinstance(node, ast.Call) and 'approx' in set(_names(node.func)):
        return True
    if isinstance(node, ast.Constant):
        return isinstance(node.value, (int, str, bool)) or node.value is None
    if isinstance(node, (ast.List, ast.Tuple)) and node.elts:
        return all(_exact_side(e) for e in node.elts)
    if isinstance(node, ast.Attribute) and node.attr in ('shape', 'size', 'ndim', 'dtype'):
        return True
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and \
            node.func.id in ('len', 'int', 'str', 'bool', 'type'):
        return True
    return False


def _suspect(node):
    """Tell whether an operand holds a value of an eigenvalue, solve or reduction."""
    if isinstance(node, ast.Call) and isinstance(node.func, ast.Name) and \
            node.func.id in ('len', 'int', 'str', 'bool', 'type', 'round'):
        return False
    return any(n in SUSPECT or n.startswith(('rms_', 'spectral_')) for n in _names(node))


def exact_comparisons(source, filename='<test>'):
    """
    Return ``file:line: text`` for every exact comparison of a suspect float.

    A line that says why it is exact (``# exact: <reason>``, as a sum of counts,
    on it or in a comment right above it) is left alone: a reviewer judges the reason.
    """
    out = []
    lines = source.splitlines()
    for node in ast.walk(ast.parse(source, filename)):
        if not isinstance(node, ast.Compare):
            continue
        span = lines[node.lineno - 1:getattr(node, 'end_lineno', node.lineno)]
        if node.lineno > 1 and lines[node.lineno - 2].lstrip().startswith('#'):
            span.append(lines[node.lineno - 2])  # the reason on the line above
        if any('# exact:' in line for line in span):
            continue
        operands = [node.left] + list(node.comparators)
        for op, (a, b) in zip(node.ops, zip(operands, operands[1:])):
            if not isinstance(op, (ast.Eq, ast.NotEq)):
                continue
            if _exact_side(a) or _exact_side(b):
                continue
            if _suspect(a) or _suspect(b):
                out.append(f'{filename}:{node.lineno}: {ast.unparse(node)}')
    return out


def test_no_test_compares_an_eigenvalue_solve_or_reduction_exactly():
    found = []
    for name in sorted(os.listdir(HERE)):
        if name.endswith('.py') and name != os.path.basename(__file__):
            path = os.path.join(HERE, name)
            with open(path, encoding='utf-8') as fh:
                found += exact_comparisons(fh.read(), name)
    assert found == []


@pytest.mark.parametrize('source', [
    'assert report.spectral_radius == 0.7\n',
    'assert np.linalg.eigvals(a)[0] == lam\n',
    'assert np.mean(x) != y\n',
    'assert got["rms"] == recorded["rms"]\n',
    'assert np.linalg.solve(a, b).tolist() == [1.0, 2.0]\n',
])
def test_an_exact_comparison_of_such_a_float_is_caught(source):
    assert len(exact_comparisons(source)) == 1


@pytest.mark.parametrize('source', [
    'assert report.spectral_radius == pytest.approx(0.7, abs=1e-9)\n',
    'assert len(np.linalg.eigvals(a)) == 12\n',
    'assert np.sum(flags == 1) == 240\n',
    'assert torque == (0.0, 0.0, 0.0)\n',
    'assert result.reason == "stable"\n',
    'assert res.rms_pre.shape == (2, 3)\n',
    'assert np.sum(alive) == n_alive  # exact: a count of booleans\n',
])
def test_a_tolerance_a_count_or_an_exact_by_construction_value_passes(source):
    assert exact_comparisons(source) == []
