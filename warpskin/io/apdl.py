"""The two ANSYS APDL macros of the ArtiSynth tongue: ``CreateMuscles.mac`` and ``Fibers.mac``.

Only the statements the tongue model needs are interpreted; ``!`` starts a comment. Both readers
return ANSYS ids (1-based element and node ids as written); mapping to 0-based indices is the
caller's business (see :mod:`warpskin.io.artisynth`).
"""

from __future__ import annotations

import os
import re

from ..errors import InputError


def _lines(path):
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such file")
    with open(path, "r", encoding="latin-1") as f:
        text = f.read()
    return path, [(i, ln.split("!", 1)[0].strip()) for i, ln in enumerate(text.splitlines(), 1)]


_NAME = re.compile(r"^muscleName\s*\(\s*(\d+)\s*\)\s*=\s*'([^']*)'\s*$", re.I)
_NB = re.compile(r"^nb_muscles\s*=\s*(\d+)\s*$", re.I)


def read_create_muscles(path):
    """Element components of ``CreateMuscles.mac``.

    Interprets ``nb_muscles = N``, ``muscleName(i) = 'NAME'``, ``ESEL,S|A,ELEM,,a[,b[,inc]]`` (element
    ids a..b inclusive with step inc; ``S`` starts a new selection, ``A`` adds to it, an id already
    selected is not added again), ``ESEL,NONE`` and ``CM,NAME,ELEM``. Reading stops after the
    ``nb_muscles``-th ``CM`` (as ArtiSynth does; later ``CMGRP``/``*DIM`` lines are not used).

    Returns a list of (name, [ANSYS element ids in expansion order], line of the ``CM``). Raises
    :class:`InputError` naming file and line for malformed or unsupported ``ESEL``/``CM`` lines and
    for component names that disagree with the ``muscleName`` list.
    """
    path, lines = _lines(path)
    nb = None
    names: dict[int, str] = {}
    comps = []
    sel: list[int] = []
    selset: set[int] = set()
    for lineno, s in lines:
        if not s:
            continue
        if nb is not None and len(comps) >= nb:
            break
        m = _NB.match(s)
        if m:
            nb = int(m.group(1))
            continue
        m = _NAME.match(s)
        if m:
            names[int(m.group(1))] = m.group(2).strip()
            continue
        f = [t.strip() for t in s.split(",")]
        key = f[0].upper()
        if key == "ESEL":
            mode = f[1].upper() if len(f) > 1 else ""
            if mode == "NONE":
                sel, selset = [], set()
                continue
            if mode not in ("S", "A") or len(f) < 5 or f[2].upper() != "ELEM":
                raise InputError(f"{path}:{lineno}: unsupported selection {s!r} (need ESEL,S|A,ELEM,,a[,b[,inc]])")
            try:
                vals = [int(v) for v in f[4:] if v != ""]
            except ValueError:
                raise InputError(f"{path}:{lineno}: non-integer element id in {s!r}") from None
            if not 1 <= len(vals) <= 3:
                raise InputError(f"{path}:{lineno}: expected 1 to 3 numbers (a, b, inc) in {s!r}")
            a = vals[0]
            b = vals[1] if len(vals) > 1 else a
            inc = vals[2] if len(vals) > 2 else 1
            if a <= 0 or b < a or inc <= 0:
                raise InputError(f"{path}:{lineno}: bad element range a={a}, b={b}, inc={inc}")
            if mode == "S":
                sel, selset = [], set()
            for e in range(a, b + 1, inc):
                if e not in selset:
                    selset.add(e)
                    sel.append(e)
        elif key == "CM":
            if len(f) < 3 or f[2].upper() != "ELEM" or not f[1]:
                raise InputError(f"{path}:{lineno}: unsupported component line {s!r} (need CM,NAME,ELEM)")
            if not sel:
                raise InputError(f"{path}:{lineno}: component {f[1]} has no selected elements")
            comps.append((f[1], list(sel), lineno))
    if not comps:
        raise InputError(f"{path}: no CM,NAME,ELEM components")
    if nb is not None and len(comps) < nb:
        raise InputError(f"{path}: nb_muscles = {nb} but only {len(comps)} components are defined")
    for i, (name, _, lineno) in enumerate(comps, 1):
        if i in names and names[i].upper() != name.upper():
            raise InputError(f"{path}:{lineno}: component {i} is {name!r} but muscleName({i}) is {names[i]!r}")
    return comps


_FIB = re.compile(r"^FIBER\s*\(\s*(\d+)\s*,\s*(\d+)\s*,\s*(\d+)\s*\)\s*=\s*(\S+)\s*$", re.I)
_NNF = re.compile(r"^NB_NODES_FIBER\s*\(\s*(\d+)\s*,\s*(\d+)\s*\)\s*=\s*(\S+)\s*$", re.I)
_NF = re.compile(r"^NB_FIBERS\s*\(\s*(\d+)\s*\)\s*=\s*(\S+)\s*$", re.I)


def read_fibers(path, n_muscles: int | None = None):
    """Fascicles of ``Fibers.mac``: ``FIBER(n,f,m) = node id``, ``NB_NODES_FIBER(f,m)``, ``NB_FIBERS(m)``.

    Returns a list over muscles m = 1..M (M = ``n_muscles`` or the largest m with ``NB_FIBERS``) of
    lists of fascicles, each a list of ANSYS node ids in order n = 1..NB_NODES_FIBER(f,m). Raises
    :class:`InputError` naming file and line for malformed statements, repeated entries, missing
    nodes of a fascicle, entries beyond the declared counts and fascicles of fewer than 2 nodes.
    """
    path, lines = _lines(path)
    fib: dict[tuple, tuple] = {}
    nnf: dict[tuple, tuple] = {}
    nf: dict[int, tuple] = {}

    def val(v, lineno):
        try:
            return int(v)
        except ValueError:
            try:
                x = float(v)
            except ValueError:
                x = None
            if x is None or x != int(x):
                raise InputError(f"{path}:{lineno}: value {v!r} is not an integer") from None
            return int(x)

    for lineno, s in lines:
        if not s:
            continue
        head = s.split("(", 1)[0].strip().upper()
        if head == "FIBER":
            m = _FIB.match(s)
            if not m:
                raise InputError(f"{path}:{lineno}: malformed FIBER statement {s!r}")
            key = tuple(int(g) for g in m.groups()[:3])
            table = fib
        elif head == "NB_NODES_FIBER":
            m = _NNF.match(s)
            if not m:
                raise InputError(f"{path}:{lineno}: malformed NB_NODES_FIBER statement {s!r}")
            key = tuple(int(g) for g in m.groups()[:2])
            table = nnf
        elif head == "NB_FIBERS":
            m = _NF.match(s)
            if not m:
                raise InputError(f"{path}:{lineno}: malformed NB_FIBERS statement {s!r}")
            key = int(m.group(1))
            table = nf
        else:
            continue
        if key in table:
            raise InputError(f"{path}:{lineno}: {head}{key} is assigned twice (first at line {table[key][1]})")
        table[key] = (val(m.groups()[-1], lineno), lineno)
    if not nf:
        raise InputError(f"{path}: no NB_FIBERS statements")
    nm = n_muscles if n_muscles is not None else max(nf)
    used_f, used_n = set(), set()
    out = []
    for mu in range(1, nm + 1):
        if mu not in nf:
            raise InputError(f"{path}: NB_FIBERS({mu}) is missing")
        count, _ = nf[mu]
        fascicles = []
        for f in range(1, count + 1):
            if (f, mu) not in nnf:
                raise InputError(f"{path}: NB_NODES_FIBER({f},{mu}) is missing (NB_FIBERS({mu}) = {count})")
            nn, ln = nnf[(f, mu)]
            used_n.add((f, mu))
            if nn < 2:
                raise InputError(f"{path}:{ln}: fascicle {f} of muscle {mu} has {nn} node(s); need at least 2")
            ids = []
            for n in range(1, nn + 1):
                if (n, f, mu) not in fib:
                    raise InputError(f"{path}:{ln}: FIBER({n},{f},{mu}) is missing (NB_NODES_FIBER({f},{mu}) = {nn})")
                ids.append(fib[(n, f, mu)][0])
                used_f.add((n, f, mu))
            fascicles.append(ids)
        out.append(fascicles)
    extra = sorted(set(fib) - used_f, key=lambda k: fib[k][1])
    if extra:
        k = extra[0]
        raise InputError(f"{path}:{fib[k][1]}: FIBER{k} lies beyond the declared node/fascicle counts")
    extra = sorted(set(nnf) - used_n, key=lambda k: nnf[k][1])
    if extra:
        k = extra[0]
        raise InputError(f"{path}:{nnf[k][1]}: NB_NODES_FIBER{k} lies beyond NB_FIBERS of its muscle")
    return out
