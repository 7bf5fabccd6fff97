"""A byte-level BPE vocabulary learned from our own prompts, in CLIP's file format.

    merges = learn(texts, max_merges=4000)
    write("bpe.txt.gz", merges)      # read back with reference.clip_tokenizer.read_bpe_file

The words are CLIP's pieces (its cleanup, lower-casing and split pattern), spelled in
CLIP's byte alphabet with "</w>" on the last symbol, so the vocabulary plugs into the
same tokenizer code (reference/clip_tokenizer.py, include/text2hoi/tokenizer.hpp) as
CLIP's own 49 408 tokens. Learning is the classic BPE of Sennrich et al.: merge the most
frequent adjacent pair (ties: the lexicographically smallest), until every corpus word is
one token or max_merges is reached. Deterministic: the same texts give the same merges.
"""

import collections
import gzip

from reference.clip_tokenizer import ClipTokenizer, SPLIT_PATTERN, byte_alphabet

__all__ = ["learn", "write"]

HEADER = "#version: 0.2 - text2hoi embedded default, learned by weights_tools/train/bpe.py"


def _words(texts):
    alphabet = byte_alphabet()
    counts = collections.Counter()
    for text in texts:
        for piece in SPLIT_PATTERN.findall(ClipTokenizer.clean(text)):
            chars = [alphabet[b] for b in piece.encode("utf-8")]
            chars[-1] += "</w>"
            counts[tuple(chars)] += 1
    return counts


def learn(texts, max_merges):
    """Merges ("a b" strings, rank order) learned from ``texts``."""
    words = _words(texts)
    merges = []
    while len(merges) < max_merges:
        pairs = collections.Counter()
        for word, n in words.items():
            for pair in zip(word, word[1:]):
                pairs[pair] += n
        if not pairs:
            break  # every word is a single token
        best = min(pairs, key=lambda p: (-pairs[p], p))
        merges.append(best[0] + " " + best[1])
        joined = best[0] + best[1]
        merged = collections.Counter()
        for word, n in words.items():
            out, i = [], 0
            while i < len(word):
                if i + 1 < len(word) and (word[i], word[i + 1]) == best:
                    out.append(joined)
                    i += 2
                else:
                    out.append(word[i])
                    i += 1
            merged[tuple(out)] += n
        words = merged
    return merges


def write(path, merges):
    """The merges as CLIP's bpe_simple_vocab_16e6.txt.gz lays them out (header, then one per line)."""
    with open(path, "wb") as raw, gzip.GzipFile(fileobj=raw, mode="wb", filename="", mtime=0) as f:
        f.write(("\n".join([HEADER] + list(merges)) + "\n").encode("utf-8"))  # mtime 0: same bytes every run
