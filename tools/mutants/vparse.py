"""Just enough Verilog-2005 to place operator mutants: a tokenizer and a recursive-descent parser for the subset
the project's RTL uses (ANSI module headers, localparam, wire/reg declarations, assign, always, function, case,
if, instances). Every mutable place is reported as a site (token offsets into the source text), so a mutant is
one text replacement and comments, strings, attributes, `ifndef SYNTHESIS` checks and module headers are never
touched. An unsupported construct is an error naming file and line: a silently skipped statement would be an
unmeasured gap in the campaign.
"""

import re

TOKEN_RE = re.compile(
    r"""
    (?P<ws>\s+)
  | (?P<lcom>//[^\n]*)
  | (?P<bcom>/\*.*?\*/)
  | (?P<attr>\(\*\s*[A-Za-z_]\w*(?:\s*=\s*[^*]*)?\*\))
  | (?P<str>"(?:\\.|[^"\\])*")
  | (?P<dir>`[A-Za-z_]\w*)
  | (?P<num>(?:\d[\d_]*)?\s*'[sS]?[bodhBODH]\s*[0-9a-fA-F_xXzZ?]+|\d[\d_]*)
  | (?P<sys>\$[A-Za-z_]\w*)
  | (?P<id>[A-Za-z_][\w$]*)
  | (?P<op><<<|>>>|===|!==|<<|>>|<=|>=|==|!=|&&|\|\||~&|~\||~\^|\^~|\+:|-:|\*\*|[-+*/%<>!~&|^?:=;,.()\[\]{}@\#])
    """,
    re.S | re.X,
)

KEYWORDS = {
    "module", "endmodule", "input", "output", "inout", "wire", "reg", "integer", "signed", "localparam",
    "parameter", "assign", "always", "initial", "begin", "end", "if", "else", "case", "casez", "casex", "endcase",
    "default", "function", "endfunction", "posedge", "negedge", "or", "genvar", "generate", "endgenerate", "for",
}


class ParseError(Exception):
    pass


class Tok:
    __slots__ = ("kind", "text", "start", "end")

    def __init__(self, kind, text, start, end):
        self.kind, self.text, self.start, self.end = kind, text, start, end

    def __repr__(self):
        return f"Tok({self.kind},{self.text!r}@{self.start})"


def tokenize(src, fname):
    toks = []
    pos = 0
    while pos < len(src):
        m = TOKEN_RE.match(src, pos)
        if not m:
            line = src.count("\n", 0, pos) + 1
            raise ParseError(f"{fname}:{line}: cannot tokenize {src[pos:pos + 20]!r}")
        kind = m.lastgroup
        if kind not in ("ws", "lcom", "bcom", "attr"):
            toks.append(Tok(kind, m.group(), m.start(), m.end()))
        pos = m.end()
    return strip_directives(toks, src, fname)


def strip_directives(toks, src, fname):
    """Drop compiler directives and the code no simulation of the project runs or that is not design logic: the
    `ifdef X` branch of a macro the builds never define (vendor primitives), and everything under
    `ifndef SYNTHESIS` (simulation-only parameter checks). The other branch of each is kept."""
    out = []
    skip = []   # stack: [skipped now, skipped in the other branch]
    i = 0
    while i < len(toks):
        t = toks[i]
        if t.kind == "dir":
            d = t.text
            if d in ("`ifdef", "`ifndef"):
                name = toks[i + 1].text
                first = d == "`ifdef" or name == "SYNTHESIS"
                other = d == "`ifndef" and name != "SYNTHESIS"
                skip.append([first, other])
                i += 2
                continue
            if d == "`else":
                if not skip:
                    raise ParseError(f"{fname}: `else without `ifdef")
                skip[-1] = [skip[-1][1], skip[-1][0]]
                i += 1
                continue
            if d == "`endif":
                if not skip:
                    raise ParseError(f"{fname}: `endif without `ifdef")
                skip.pop()
                i += 1
                continue
            # `timescale 1ns/1ps, `default_nettype none: the rest of the line is the directive's argument.
            line_end = src.find("\n", t.end)
            i += 1
            while i < len(toks) and toks[i].start < line_end:
                i += 1
            continue
        if not any(s[0] for s in skip):
            out.append(t)
        i += 1
    return out


# ---------------------------------------------------------------------------------------------- expressions
# Binary precedence, lowest first (Verilog-2005 table 5-4); ?: is handled above these.
BIN_LEVELS = [
    ["||"], ["&&"], ["|", "~|"], ["^", "~^", "^~"], ["&", "~&"], ["==", "!=", "===", "!=="],
    ["<", "<=", ">", ">="], ["<<", ">>", "<<<", ">>>"], ["+", "-"], ["*", "/", "%"], ["**"],
]
UNARY = {"+", "-", "!", "~", "&", "~&", "|", "~|", "^", "~^", "^~"}


class Node:
    """kind: bin, un, tern, num, id, sel (x[i]), slice (x[a:b]), pslice (x[b +: w]), concat, repl, call, paren.
    a, b: first and last token index (inclusive); op: index of the operator token; kids: sub-expressions."""

    __slots__ = ("kind", "a", "b", "op", "kids")

    def __init__(self, kind, a, b, op=None, kids=()):
        self.kind, self.a, self.b, self.op, self.kids = kind, a, b, op, list(kids)


class Parser:
    def __init__(self, toks, fname, src):
        self.t = toks
        self.i = 0
        self.fname = fname
        self.src = src
        self.sites = []   # (kind, payload) collected by the module walker

    # -- helpers
    def err(self, msg):
        tok = self.t[min(self.i, len(self.t) - 1)]
        line = self.src.count("\n", 0, tok.start) + 1
        raise ParseError(f"{self.fname}:{line}: {msg} (at {tok.text!r})")

    def peek(self, k=0):
        j = self.i + k
        return self.t[j].text if j < len(self.t) else None

    def eat(self, text=None):
        if self.i >= len(self.t):
            self.err("unexpected end of file")
        tok = self.t[self.i]
        if text is not None and tok.text != text:
            self.err(f"expected {text!r}")
        self.i += 1
        return self.i - 1

    def skip_to(self, text):
        """Skip to the matching `text` at bracket depth 0; returns its index."""
        depth = 0
        while self.i < len(self.t):
            x = self.t[self.i].text
            if x == text and depth == 0:
                return self.eat()
            if x in ("(", "[", "{"):
                depth += 1
            elif x in (")", "]", "}"):
                depth -= 1
            self.i += 1
        self.err(f"no {text!r} found")

    # -- expressions
    def expr(self):
        c = self.binary(0)
        if self.peek() == "?":
            q = self.eat()
            x = self.expr()
            self.eat(":")
            y = self.expr()
            return Node("tern", c.a, y.b, q, [c, x, y])
        return c

    def binary(self, level):
        if level == len(BIN_LEVELS):
            return self.unary()
        left = self.binary(level + 1)
        while self.peek() in BIN_LEVELS[level] and self.t[self.i].kind == "op":
            op = self.eat()
            right = self.binary(level + 1)
            left = Node("bin", left.a, right.b, op, [left, right])
        return left

    def unary(self):
        if self.peek() in UNARY and self.t[self.i].kind == "op":
            op = self.eat()
            x = self.unary()
            return Node("un", op, x.b, op, [x])
        return self.postfix(self.primary())

    def primary(self):
        tok = self.t[self.i]
        if tok.kind == "num":
            j = self.eat()
            return Node("num", j, j)
        if tok.kind in ("id", "sys") and tok.text not in KEYWORDS:
            j = self.eat()
            if self.peek() == "(":   # function or system function call
                self.eat("(")
                args = []
                while self.peek() != ")":
                    args.append(self.expr())
                    if self.peek() == ",":
                        self.eat(",")
                e = self.eat(")")
                return Node("call", j, e, None, args)
            return Node("id", j, j)
        if tok.text == "(":
            a = self.eat("(")
            x = self.expr()
            b = self.eat(")")
            return Node("paren", a, b, None, [x])
        if tok.text == "{":
            a = self.eat("{")
            first = self.expr()
            if self.peek() == "{":   # replication {n{...}}
                inner = self.primary()
                b = self.eat("}")
                return Node("repl", a, b, None, [first, inner])
            kids = [first]
            while self.peek() == ",":
                self.eat(",")
                kids.append(self.expr())
            b = self.eat("}")
            return Node("concat", a, b, None, kids)
        self.err("expected an expression")

    def postfix(self, x):
        while self.peek() == "[":
            self.eat("[")
            hi = self.expr()
            if self.peek() == ":":
                self.eat(":")
                lo = self.expr()
                b = self.eat("]")
                x = Node("slice", x.a, b, None, [x, hi, lo])
            elif self.peek() in ("+:", "-:"):
                op = self.eat()
                w = self.expr()
                b = self.eat("]")
                x = Node("pslice", x.a, b, op, [x, hi, w])
            else:
                b = self.eat("]")
                x = Node("sel", x.a, b, None, [x, hi])
        return x

    # -- statements
    def statement(self, ctx, depth=0):
        """depth: number of enclosing if / case branches within the always block."""
        x = self.peek()
        if x == "begin":
            self.eat()
            if self.peek() == ":":
                self.eat(":")
                self.eat()
            while self.peek() != "end":
                self.statement(ctx, depth)
            self.eat("end")
            return
        if x == "if":
            kw = self.eat()
            lp = self.eat("(")
            c = self.expr()
            rp = self.eat(")")
            self.sites.append(("if", dict(kw=kw, lp=lp, rp=rp, cond=c, ctx=ctx)))
            self.sites.append(("expr", dict(node=c, ctx=ctx)))
            self.statement(ctx, depth + 1)
            if self.peek() == "else":
                self.eat()
                self.statement(ctx, depth + 1)
            return
        if x in ("case", "casez", "casex"):
            self.eat()
            self.eat("(")
            sel = self.expr()
            self.eat(")")
            self.sites.append(("expr", dict(node=sel, ctx=ctx)))
            while self.peek() != "endcase":
                if self.peek() == "default":
                    self.eat()
                    if self.peek() == ":":
                        self.eat()
                else:
                    while True:
                        lab = self.expr()
                        self.sites.append(("expr", dict(node=lab, ctx=ctx, label=True)))
                        if self.peek() == ",":
                            self.eat()
                            continue
                        break
                    self.eat(":")
                self.statement(ctx, depth + 1)
            self.eat("endcase")
            return
        if x == ";":
            self.eat()
            return
        if self.t[self.i].kind == "sys":   # $display(...); simulation only
            self.skip_to(";")
            return
        if self.t[self.i].kind == "id" and x not in KEYWORDS:
            a = self.i
            lhs = self.postfix(self.primary())
            if self.peek() not in ("=", "<="):
                self.err("expected = or <=")
            self.eat()
            rhs = self.expr()
            semi = self.eat(";")
            self.sites.append(("assign", dict(a=a, semi=semi, lhs=lhs, rhs=rhs, ctx=ctx, kind="proc", depth=depth)))
            self.sites.append(("expr", dict(node=rhs, ctx=ctx)))
            return
        if x == "{":   # concatenation on the left-hand side
            lhs = self.primary()
            self.eat() if self.peek() in ("=", "<=") else self.err("expected = or <=")
            rhs = self.expr()
            semi = self.eat(";")
            self.sites.append(("assign", dict(a=lhs.a, semi=semi, lhs=lhs, rhs=rhs, ctx=ctx, kind="proc")))
            self.sites.append(("expr", dict(node=rhs, ctx=ctx)))
            return
        self.err("unsupported statement")

    # -- module items
    def module(self):
        self.eat("module")
        self.eat()   # name
        self.skip_to(";")   # parameter and port lists: never mutated
        while self.peek() != "endmodule":
            self.item()
        self.eat("endmodule")

    def range_(self):
        """[msb:lsb] of a declaration; returns (lbracket, msb node, lsb node, rbracket)."""
        lb = self.eat("[")
        hi = self.expr()
        self.eat(":")
        lo = self.expr()
        rb = self.eat("]")
        return lb, hi, lo, rb

    def item(self):
        x = self.peek()
        if x in ("localparam", "parameter"):
            self.eat()
            sized = False
            if self.peek() in ("signed", "integer"):
                self.eat()
            if self.peek() == "[":
                self.range_()
                sized = True
            while True:
                self.eat()   # name
                self.eat("=")
                v = self.expr()
                if sized and x == "localparam":
                    self.sites.append(("expr", dict(node=v, ctx="localparam", const_only=True)))
                if self.peek() == ",":
                    self.eat()
                    continue
                break
            self.eat(";")
            return
        if x in ("input", "output", "inout", "integer", "genvar"):
            self.skip_to(";")
            return
        if x in ("wire", "reg"):
            self.eat()
            if self.peek() == "signed":
                self.eat()
            rng = self.range_() if self.peek() == "[" else None
            while True:
                name = self.eat()
                if self.peek() == "[":   # memory: unpacked range, not a width
                    self.range_()
                if rng is not None:
                    self.sites.append(("width", dict(rng=rng, name=name)))
                if self.peek() == "=":
                    eq = self.eat()
                    v = self.expr()
                    self.sites.append(("declinit", dict(eq=eq, rhs=v, name=name)))
                    self.sites.append(("expr", dict(node=v, ctx="wire",
                                                    sink=self.t[name].text.startswith("unused"))))
                if self.peek() == ",":
                    self.eat()
                    continue
                break
            self.eat(";")
            return
        if x == "assign":
            a = self.eat()
            while True:
                lhs = self.postfix(self.primary())
                self.eat("=")
                v = self.expr()
                self.sites.append(("expr", dict(node=v, ctx="assign")))
                if self.peek() == ",":
                    self.eat()
                    continue
                break
            semi = self.eat(";")
            self.sites.append(("assign", dict(a=a, semi=semi, lhs=lhs, rhs=v, ctx="assign", kind="cont")))
            return
        if x == "always":
            self.eat()
            self.eat("@")
            ctx = "comb"
            if self.peek() == "*":
                self.eat()
            else:
                a = self.eat("(")
                b = self.skip_to(")")
                if any(t.text in ("posedge", "negedge") for t in self.t[a:b]):
                    ctx = "seq"
            self.statement(ctx)
            return
        if x == "initial":
            # Initial blocks are simulation set-up (power-up contents): never mutated, so they are skipped, not
            # parsed (they may hold statements the parser does not know, e.g. the `for` that zeroes a memory).
            self.eat()
            if self.peek() == "begin":
                depth = 0
                while True:
                    y = self.t[self.eat()].text
                    if y == "begin":
                        depth += 1
                    elif y == "end":
                        depth -= 1
                        if depth == 0:
                            return
            self.skip_to(";")
            return
        if x == "function":
            self.eat()
            if self.peek() == "[":
                self.range_()
            self.eat()   # name
            self.eat(";")
            while self.peek() in ("input", "reg", "integer"):
                self.skip_to(";")
            while self.peek() != "endfunction":
                self.statement("function")
            self.eat("endfunction")
            return
        if self.t[self.i].kind == "id":   # instance: module_name [#(...)] inst_name ( .port(expr), ... );
            self.eat()
            if self.peek() == "#":
                self.eat()
                self.eat("(")
                self.skip_to(")")
            self.eat()   # instance name
            self.eat("(")
            while self.peek() != ")":
                self.eat(".")
                self.eat()
                self.eat("(")
                if self.peek() != ")":
                    v = self.expr()
                    self.sites.append(("expr", dict(node=v, ctx="port", const_only=False)))
                self.eat(")")
                if self.peek() == ",":
                    self.eat()
            self.eat(")")
            self.eat(";")
            return
        self.err("unsupported module item")

    def parse(self):
        while self.i < len(self.t):
            if self.peek() == "module":
                self.module()
            else:
                self.err("expected module")
        return self.sites
