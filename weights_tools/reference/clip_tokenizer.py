"""Reference implementation of OpenAI CLIP's text tokenizer (SimpleTokenizer and
clip.tokenize), the parity reference for include/text2hoi/tokenizer.hpp.

Our own code, written from CLIP's documented behaviour; it uses the same libraries
CLIP uses for the same steps (html.unescape from the standard library, the `regex`
module — Debian python3-regex — for the split), so the pieces they define are exact.

encode(text):
    1. ftfy_subset(text)                  (CLIP runs ftfy.fix_text; see below)
    2. html.unescape twice, str.strip()
    3. every run of regex \\s -> one space, str.strip()
    4. str.lower()
    5. split with SPLIT_PATTERN (IGNORECASE); each piece -> its UTF-8 bytes -> the
       byte alphabet (bytes_to_unicode) -> BPE with "</w>" on the last symbol;
       the pieces "<|startoftext|>" / "<|endoftext|>" are the special tokens.
tokenize(text, context_length=77): [sot] + encode + [eot], truncated to
    context_length with the last entry forced to eot (clip.tokenize(truncate=True)),
    zero padded.  release_layout: tokenize(..., 22) zero padded to 77, as the Text2HOI
    release does (lib/networks/clip.py: max_text_len 20 + start + end).

ftfy_subset — what we reproduce of ftfy.fix_text (ftfy 6 defaults), in ftfy's order:
    fix_c1_controls (U+0080..U+009F read as Windows-1252, the undefined five kept),
    fix_latin_ligatures, fix_character_width (NFKC of U+FF01..U+FFEF, U+3000 -> ' '),
    uncurl_quotes (U+02BC, U+2018..U+201B -> ', U+201C..U+201F -> "),
    remove_terminal_escapes (ESC [ digits/; letter; ASCII digits only here),
    remove_control_chars (U+0000..U+0008, U+000B, U+000E..U+001F, U+007F,
    U+206A..U+206F, U+FEFF, U+FFF9..U+FFFC), then NFC normalisation.
Not reproduced: ftfy's own HTML unescaping (it runs when the line has no '<' and
knows upper-case names such as &EACUTE;) and mojibake repair (fix_encoding and its
helpers).  Text that needs those tokenizes as CLIP
would tokenize it without ftfy.  fix_line_breaks and fix_surrogates change nothing
that reaches the tokens (line breaks are whitespace; UTF-8 input has no surrogates).

Vocabulary layout (CLIP's, from bpe_simple_vocab_16e6.txt.gz): line 0 is a version
header, lines 1..48894 are the merges in rank order; tokens = the 256 byte-alphabet
characters (in bytes_to_unicode's order: the bytes that stand for themselves, then the
others), the same with "</w>", one token per merge (its two parts joined), then
"<|startoftext|>", "<|endoftext|>" (49408 in all).  When names repeat, the last id
and the last rank win, as in CLIP's dicts.
"""

import gzip
import html
import unicodedata

import regex

__all__ = ["SOT", "EOT", "CLIP_N_MERGES", "SPLIT_PATTERN", "byte_alphabet", "alphabet_tokens", "read_bpe_file",
           "ftfy_subset", "ClipTokenizer"]

SOT = "<|startoftext|>"
EOT = "<|endoftext|>"
CLIP_N_MERGES = 49152 - 256 - 2  # the slice CLIP takes of the merge file: 48894
SPLIT_PATTERN = regex.compile(
    r"""<\|startoftext\|>|<\|endoftext\|>|'s|'t|'re|'ve|'m|'ll|'d|[\p{L}]+|[\p{N}]|[^\s\p{L}\p{N}]+""",
    regex.IGNORECASE)
_WHITESPACE = regex.compile(r"\s+")


_PRINTABLE = list(range(0x21, 0x7F)) + list(range(0xA1, 0xAD)) + list(range(0xAE, 0x100))


def byte_alphabet():
    """The printable character standing for each byte 0..255 (CLIP's bytes_to_unicode):
    bytes '!'..'~', U+00A1..U+00AC and U+00AE..U+00FF stand for themselves, the other
    68 bytes, in increasing order, for U+0100, U+0101, ..."""
    out, spare = [], 0x100
    for b in range(256):
        if b in _PRINTABLE:
            out.append(chr(b))
        else:
            out.append(chr(spare))
            spare += 1
    return out


def alphabet_tokens():
    """The first 256 tokens: the alphabet in CLIP's order, the bytes that stand for
    themselves first, then U+0100... (not byte order)."""
    alphabet = byte_alphabet()
    return [alphabet[b] for b in _PRINTABLE] + [alphabet[b] for b in range(256) if b not in _PRINTABLE]


def read_bpe_file(path, n_merges=CLIP_N_MERGES):
    """(tokens, merges) from a CLIP-format .txt.gz: merges as "a b" strings, rank order;
    n_merges None takes every merge line (a vocabulary of our own, weights_tools/train/bpe.py)."""
    with gzip.open(path, "rb") as f:
        lines = f.read().decode("utf-8").split("\n")
    if n_merges is None:
        n_merges = len([line for line in lines[1:] if line.strip()])
    if len(lines) < 1 + n_merges:
        raise ValueError("%s has %d merge lines, expected at least %d" % (path, len(lines) - 1, n_merges))
    merges = []
    for i, line in enumerate(lines[1:1 + n_merges], start=1):
        parts = line.split()
        if len(parts) != 2:
            raise ValueError("%s line %d: %r is not a merge 'a b'" % (path, i + 1, line))
        merges.append(parts[0] + " " + parts[1])
    alphabet = alphabet_tokens()
    tokens = alphabet + [c + "</w>" for c in alphabet] + [m.replace(" ", "") for m in merges] + [SOT, EOT]
    return tokens, merges


def _width_map():
    out = {0x3000: " "}
    for c in range(0xFF01, 0xFFF0):
        alt = unicodedata.normalize("NFKC", chr(c))
        if alt != chr(c):
            out[c] = alt
    return out


def _c1_map():
    out = {}
    for b in range(0x80, 0xA0):
        try:
            out[b] = bytes([b]).decode("cp1252")
        except UnicodeDecodeError:
            pass  # undefined in Windows-1252: ftfy keeps the character
    return out


_LIGATURES = {
    "\u0132": "IJ", "\u0133": "ij", "\u0149": "\u02bcn",
    "\u01c4": "D\u017d", "\u01c5": "D\u017e", "\u01c6": "d\u017e", "\u01c7": "LJ", "\u01c8": "Lj", "\u01c9": "lj",
    "\u01ca": "NJ", "\u01cb": "Nj", "\u01cc": "nj", "\u01f1": "DZ", "\u01f2": "Dz", "\u01f3": "dz",
    "\ufb00": "ff", "\ufb01": "fi", "\ufb02": "fl", "\ufb03": "ffi", "\ufb04": "ffl", "\ufb05": "\u017ft", "\ufb06": "st",
}
_C1 = str.maketrans(_c1_map())
_LIG = str.maketrans(_LIGATURES)
_WIDTH = str.maketrans(_width_map())
_QUOTES = str.maketrans({**{c: "'" for c in "\u02bc\u2018\u2019\u201a\u201b"}, **{c: '"' for c in "\u201c\u201d\u201e\u201f"}})
_ESCAPES = regex.compile(r"\x1b\[[0-9;]*[a-zA-Z]")
_CONTROLS = str.maketrans({c: None for c in list(range(0x00, 0x09)) + [0x0B] + list(range(0x0E, 0x20)) + [0x7F] +
                           list(range(0x206A, 0x2070)) + [0xFEFF] + list(range(0xFFF9, 0xFFFD))})


def ftfy_subset(text):
    """The per-character fixes of ftfy.fix_text listed in the module docstring,
    repeated until nothing changes, as ftfy does."""
    while True:
        fixed = text.translate(_C1).translate(_LIG).translate(_WIDTH).translate(_QUOTES)
        fixed = unicodedata.normalize("NFC", _ESCAPES.sub("", fixed).translate(_CONTROLS))
        if fixed == text:
            return fixed
        text = fixed


class ClipTokenizer:
    def __init__(self, tokens, merges):
        self.tokens = list(tokens)
        self.encoder = {t: i for i, t in enumerate(self.tokens)}  # last id wins
        self.ranks = {tuple(m.split(" ")): r for r, m in enumerate(merges)}  # last rank wins
        self.sot = self.encoder[SOT]
        self.eot = self.encoder[EOT]
        self.alphabet = byte_alphabet()

    @classmethod
    def from_bpe_file(cls, path, n_merges=CLIP_N_MERGES):
        return cls(*read_bpe_file(path, n_merges))

    @staticmethod
    def clean(text, ftfy=True):
        """The lower-cased text the split sees."""
        if ftfy:
            text = ftfy_subset(text)
        text = html.unescape(html.unescape(text)).strip()
        text = _WHITESPACE.sub(" ", text).strip()
        return text.lower()

    def pieces(self, text, ftfy=True):
        return SPLIT_PATTERN.findall(self.clean(text, ftfy))

    def bpe(self, symbols):
        """Merges the lowest-ranked adjacent pair, every non-overlapping occurrence of
        it from left to right, until no adjacent pair has a rank."""
        word = list(symbols)
        while len(word) > 1:
            best = None
            for pair in zip(word, word[1:]):
                r = self.ranks.get(pair)
                if r is not None and (best is None or r < best[0]):
                    best = (r, pair)
            if best is None:
                break
            first, second = best[1]
            merged, i = [], 0
            while i < len(word):
                if i + 1 < len(word) and word[i] == first and word[i + 1] == second:
                    merged.append(first + second)
                    i += 2
                else:
                    merged.append(word[i])
                    i += 1
            word = merged
        return word

    def encode(self, text, ftfy=True):
        ids = []
        for piece in self.pieces(text, ftfy):
            if piece in (SOT, EOT):
                ids.append(self.encoder[piece])
                continue
            chars = [self.alphabet[b] for b in piece.encode("utf-8")]
            chars[-1] += "</w>"
            ids.extend(self.encoder[s] for s in self.bpe(chars))
        return ids

    def tokenize(self, text, context_length=77, padded_length=0, ftfy=True):
        """clip.tokenize(text, context_length, truncate=True)[0], zero padded to
        max(context_length, padded_length)."""
        ids = [self.sot] + self.encode(text, ftfy) + [self.eot]
        if len(ids) > context_length:
            ids = ids[:context_length]
            ids[-1] = self.eot
        return ids + [0] * (max(context_length, padded_length) - len(ids))

    def release_layout(self, text, token_context=22, context_length=77):
        return self.tokenize(text, token_context, context_length)
