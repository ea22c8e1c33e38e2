"""Operator mutants of one Verilog file, from the sites vparse finds.

Operators (the `op` field of a mutant id):
  rel     relational: < <-> <=, > <-> >= (boundary) and < <-> >=, > <-> <= (negation); == <-> !=
  arith   + <-> -, * -> +
  shift   << <-> >>, >>> -> >>, <<< -> <<
  logic   && <-> ||, & <-> |, ^ -> |
  inv     a ~ or ! removed
  const   a literal n -> n+1, n-1, 0 (width and base kept; 1-bit literals flipped)
  slice   x[a:b] -> x[a-1:b], x[a:b+1]; x[n] -> x[n-1], x[n+1]; x[b +: w] -> x[b +: w-1]
  width   a wire/reg declared [n:0] -> [n-1:0] (ports are never touched)
  cond    if (c) -> if (!(c)); c ? a : b -> !(c) ? a : b
  stuck1  if (c) -> if (1'b1)   (an enable stuck at always)
  stuck0  if (c) -> if (1'b0)   (an enable stuck at never)
  delete  an assignment removed (procedural: replaced by the null statement; assign / wire initialiser: dropped);
          not generated for the hold default `a_d = a_q;` of a register written `a_q <= a_d;` on every edge (the
          latch left behind holds a_q: equivalent by construction)
Wires named unused* (lint sinks that collect deliberately dropped bits; nothing reads them) are not mutated.

Ids are `file:line:col:op:k:hash`. k numbers the variants of one operator at one place; the hash (8 hex digits)
is taken over the file, the operator, the text of the source line, which occurrence of that line text it is,
the column within the stripped line and the replacement, so it survives edits elsewhere in the file (the line
number in the id does not). Shards, reports, the CI list and the equivalents file match mutants by
`file` + `hash`.
"""

import hashlib
import re

import vparse

REL = {"<": ["<=", ">="], "<=": ["<", ">"], ">": [">=", "<="], ">=": [">", "<"], "==": ["!="], "!=": ["=="]}
ARITH = {"+": ["-"], "-": ["+"], "*": ["+"]}
SHIFT = {"<<": [">>"], ">>": ["<<"], ">>>": [">>"], "<<<": ["<<"]}
LOGIC = {"&&": ["||"], "||": ["&&"], "&": ["|"], "|": ["&"], "^": ["|"]}

NUM_RE = re.compile(r"^(?:(\d[\d_]*)\s*)?'([sS]?)([bodhBODH])\s*([0-9a-fA-F_]+)$")
BASES = {"b": 2, "o": 8, "d": 10, "h": 16}


def parse_num(text):
    """(width or None, signed flag, base letter, value) or None for x/z literals."""
    if re.fullmatch(r"\d[\d_]*", text):
        return None, "", None, int(text.replace("_", ""))
    m = NUM_RE.match(text)
    if not m:
        return None
    w = int(m.group(1).replace("_", "")) if m.group(1) else None
    base = m.group(3).lower()
    try:
        v = int(m.group(4).replace("_", ""), BASES[base])
    except ValueError:
        return None
    return w, m.group(2), base, v


def fmt_num(w, s, base, v):
    if base is None:
        return str(v)
    digits = {"b": format(v, "b"), "o": format(v, "o"), "d": str(v), "h": format(v, "X")}[base]
    if base == "b" and w is not None:
        digits = digits.zfill(w)   # 2'b10 -> 2'b00, not 2'b0
    return f"{w if w is not None else ''}'{s}{base}{digits}"


def const_variants(text):
    p = parse_num(text)
    if p is None:
        return []
    w, s, base, v = p
    if w == 1:
        return [fmt_num(w, s, base, 1 - v)]
    lim = (1 << w) if w is not None else None
    out = []
    for nv in (v + 1, v - 1, 0):
        if nv < 0 or nv == v or (lim is not None and nv >= lim):
            continue
        t = fmt_num(w, s, base, nv)
        if t not in out:
            out.append(t)
    return out


def num_value(p, node):
    if node is not None and node.kind == "num":
        q = parse_num(p.t[node.a].text)
        if q is not None:
            return q[3]
    return None


class Gen:
    def __init__(self, relpath, src):
        self.relpath = relpath
        self.src = src
        self.toks = vparse.tokenize(src, relpath)
        self.p = vparse.Parser(self.toks, relpath, src)
        self.raw = []   # (start, end, replacement, op)

    def add(self, start, end, repl, op):
        self.raw.append((start, end, repl, op))

    def tok_repl(self, i, repl, op):
        t = self.toks[i]
        self.add(t.start, t.end, repl, op)

    def span(self, node):
        return self.toks[node.a].start, self.toks[node.b].end

    def walk(self, n, const_only=False):
        t = self.toks
        if n.kind == "num":
            for v in const_variants(t[n.a].text):
                self.tok_repl(n.a, v, "const")
            return
        if n.kind in ("slice", "sel", "pslice"):
            base = n.kids[0]
            self.walk(base, const_only)
            if n.kind == "slice":
                hi, lo = n.kids[1], n.kids[2]
                vh, vl = num_value(self.p, hi), num_value(self.p, lo)
                if not const_only and vh is not None and vl is not None:
                    if vh - 1 >= vl:
                        self.tok_repl(hi.a, str(vh - 1), "slice")
                    if vl + 1 <= vh:
                        self.tok_repl(lo.a, str(vl + 1), "slice")
                for k in (hi, lo):
                    if k.kind != "num":
                        self.walk(k, const_only)
            elif n.kind == "sel":
                ix = n.kids[1]
                v = num_value(self.p, ix)
                if v is not None:
                    if not const_only:
                        if v > 0:
                            self.tok_repl(ix.a, str(v - 1), "slice")
                        self.tok_repl(ix.a, str(v + 1), "slice")
                else:
                    self.walk(ix, const_only)
            else:
                b, w = n.kids[1], n.kids[2]
                self.walk(b, const_only)
                vw = num_value(self.p, w)
                if not const_only and vw is not None and vw > 1:
                    self.tok_repl(w.a, str(vw - 1), "slice")
            return
        if const_only:
            for k in n.kids:
                self.walk(k, True)
            return
        if n.kind == "bin":
            o = t[n.op].text
            for table, name in ((REL, "rel"), (ARITH, "arith"), (SHIFT, "shift"), (LOGIC, "logic")):
                for r in table.get(o, []):
                    self.tok_repl(n.op, r, name)
        elif n.kind == "un":
            if t[n.op].text in ("~", "!"):
                self.tok_repl(n.op, "", "inv")
        elif n.kind == "tern":
            a, b = self.span(n.kids[0])
            self.add(a, b, "!(" + self.src[a:b] + ")", "cond")
        for k in n.kids:
            self.walk(k)

    def generate(self):
        sites = self.p.parse()
        t = self.toks
        # Registers written `a_q <= a_d;` on every edge (no reset, no enable): deleting the hold default
        # `a_d = a_q;` of a combinational block leaves a latch that holds the last a_d, which is a_q after every
        # edge: the same behaviour, so that delete is not generated (it would only add equivalent mutants).
        free_running = {(t[d["rhs"].a].text, t[d["lhs"].a].text) for kind, d in sites
                        if kind == "assign" and d["ctx"] == "seq" and d.get("depth") == 0
                        and d["lhs"].kind == "id" and d["rhs"].kind == "id"}
        for kind, d in sites:
            if kind == "expr":
                if d.get("sink"):
                    continue
                self.walk(d["node"], const_only=d.get("const_only", False) or d.get("label", False))
            elif kind == "if":
                a, b = self.span(d["cond"])
                text = self.src[a:b]
                self.add(a, b, "!(" + text + ")", "cond")
                if text not in ("1'b1", "1'b0"):
                    self.add(a, b, "1'b1", "stuck1")
                    self.add(a, b, "1'b0", "stuck0")
            elif kind == "assign":
                if (d["ctx"] == "comb" and d["lhs"].kind == "id" and d["rhs"].kind == "id"
                        and (t[d["lhs"].a].text, t[d["rhs"].a].text) in free_running):
                    continue
                a, b = t[d["a"]].start, t[d["semi"]].end
                self.add(a, b, ";" if d["kind"] == "proc" else "", "delete")
            elif kind == "declinit":
                if t[d["name"]].text.startswith("unused"):
                    continue
                self.add(t[d["eq"]].start, t[d["rhs"].b].end, "", "delete")
            elif kind == "width":
                if t[d["name"]].text.startswith("unused"):
                    continue
                lb, hi, lo, rb = d["rng"]
                vh, vl = num_value(self.p, hi), num_value(self.p, lo)
                if vh is not None and vl == 0 and vh >= 1:
                    self.tok_repl(hi.a, str(vh - 1), "width")
        return self.finish()

    def finish(self):
        lines = self.src.split("\n")
        line_starts = [0]
        for ln in lines[:-1]:
            line_starts.append(line_starts[-1] + len(ln) + 1)
        # occurrence index of each stripped line text
        occ = {}
        occ_of_line = []
        for ln in lines:
            s = ln.strip()
            occ_of_line.append(occ.get(s, 0))
            occ[s] = occ.get(s, 0) + 1
        seen = set()
        out = []
        counter = {}
        import bisect

        for start, end, repl, op in sorted(self.raw, key=lambda r: (r[0], r[1], r[3], r[2])):
            key = (start, end, repl)
            if key in seen or self.src[start:end] == repl:
                continue
            seen.add(key)
            li = bisect.bisect_right(line_starts, start) - 1
            line_text = lines[li]
            col = start - line_starts[li] + 1
            indent = len(line_text) - len(line_text.lstrip())
            k = counter.get((li, col, op), 0)
            counter[(li, col, op)] = k + 1
            h = hashlib.sha1(
                "|".join([self.relpath, op, line_text.strip(), str(occ_of_line[li]), str(col - indent),
                          self.src[start:end], repl]).encode()
            ).hexdigest()[:8]
            mid = f"{self.relpath}:{li + 1}:{col}:{op}:{k}:{h}"
            out.append(dict(id=mid, file=self.relpath, line=li + 1, col=col, op=op, k=k, hash=h, start=start,
                            end=end, orig=self.src[start:end], repl=repl))
        return out


def mutants_of(relpath, src):
    return Gen(relpath, src).generate()


def apply(src, m):
    return src[:m["start"]] + m["repl"] + src[m["end"]:]
