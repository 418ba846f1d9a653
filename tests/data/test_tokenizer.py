"""The tokenizer must give bert-base-uncased ids exactly (DUET's pre-encoded files use them): against HF's BERT
tokenizers, and against the ids the world's texts had before the ``tokenizers`` library took over."""

from __future__ import annotations

import gzip
import json
import random
from pathlib import Path

import pytest

from samenav.data.tokenizer import BertTokenizer, default_tokenizer, default_vocab_path
from samenav.world.episodes.common import Encoder

WORLD_IDS = Path(__file__).parents[1] / "fixtures" / "tokenizer" / "tiny_world_ids.json.gz"

_WORD_TEXT = (
    "walk past the kitchen turn left right go straight upstairs downstairs stop wait bedroom bathroom hallway "
    "couch sofa table chair fireplace unaffable xylophone refrigerator doorway staircase 2nd 3rd 10m 2.5 "
    "café naïve façade Ångström Zürich résumé coöperate São élève İstanbul ﬁle ½ ® © ™ € £ ¥ "
    "東京 北京市 한국어 日本語 Привет мир σοφία עברית العربية हिन्दी ไทย 🙂 👍🏽 "
    "don't it's o'clock e-mail a/b x+y 50% $5 #1 @home ^_^ `quoted` ~tilde| {brace} [bracket] <angle> "
    "...... !!! ??? ;: -- — – … « » “ ” ‘ ’ "
)
WORDS = _WORD_TEXT.split()
ODD = ["\t", "\n", "\r\n", "\u00a0", "\u200b", "\u3000", "\x00", "\ufffd", "\x07", "  ", "\u0301", "\ufeff"]


def _sentences(n: int, seed: int = 0) -> list[str]:
    rng = random.Random(seed)
    out = []
    for _ in range(n):
        words = [rng.choice(WORDS) for _ in range(rng.randint(1, 40))]
        if rng.random() < 0.5:
            words = [w.upper() if rng.random() < 0.2 else w.capitalize() if rng.random() < 0.2 else w for w in words]
        text = ""
        for w in words:
            text += w + (rng.choice(ODD) if rng.random() < 0.1 else " ")
        if rng.random() < 0.05:
            text += "a" * rng.randint(95, 110)
        out.append(text)
    return out


@pytest.fixture(scope="module")
def tok() -> BertTokenizer:
    return default_tokenizer()


def test_matches_huggingface(tok: BertTokenizer) -> None:
    """HF's BERT tokenizer (since transformers 5 itself on ``tokenizers``) and its pure-Python one (``BertTokenizer``
    before 5, ``BertTokenizerLegacy`` since): an implementation that shares no code with ours."""
    transformers = pytest.importorskip("transformers")
    vocab = str(default_vocab_path())
    refs = [cls(vocab, do_lower_case=True) for name in ("BertTokenizer", "BertTokenizerLegacy")
            if (cls := getattr(transformers, name, None)) is not None]  # fmt: skip
    for ref in refs:
        for text in _sentences(300):
            assert tok.tokenize(text) == ref.tokenize(text), (type(ref).__name__, text)
            assert tok.encode(text) == ref.encode(text), (type(ref).__name__, text)
            assert tok.encode(text, max_len=12) == ref.encode(text, max_length=12, truncation=True), text
    assert any(not hasattr(r, "backend_tokenizer") for r in refs), "no pure-Python reference in this transformers"


def test_hand_written(tok: BertTokenizer) -> None:
    assert tok.tokenize("Hello,World! Café\tNAÏVE") == ["hello", ",", "world", "!", "cafe", "naive"]
    assert tok.tokenize("a$b^c`d~e") == ["a", "$", "b", "^", "c", "`", "d", "~", "e"]  # ASCII symbols split too
    assert tok.tokenize("走到go") == ["[UNK]", "[UNK]", "go"]  # each CJK character is a word (not in this vocab)
    assert tok.tokenize("x\x00y\u200bz\x07") == tok.tokenize("xyz")  # control / zero-width characters dropped
    assert tok.tokenize("unaffable") == ["una", "##ffa", "##ble"]
    assert tok.tokenize("a" * 101) == ["[UNK]"]
    assert tok.tokenize("☃") == ["[UNK]"]  # no piece matches
    ids = tok.encode("walk to the kitchen.")
    assert ids[0] == tok.cls_id == 101 and ids[-1] == tok.sep_id == 102 and tok.pad_id == 0
    assert tok.decode(ids) == "walk to the kitchen ."
    assert tok.decode(tok.encode("unaffable")) == "unaffable"


def test_the_world_texts_keep_their_ids(tok: BertTokenizer) -> None:
    """Every text of the tiny world: the same ids as samenav's hand-written WordPiece gave (so worlds generated
    before keep their encodings), through the world's own encoder too, truncated either way."""
    ref = json.loads(gzip.decompress(WORLD_IDS.read_bytes()))
    assert len(ref["texts"]) > 500
    world = Encoder(tok)
    for text, ids in zip(ref["texts"], ref["ids"], strict=True):
        assert tok.encode(text) == ids, text
        body = ids[1:-1]
        assert world.encode(text, 40) == tok.encode(text, 40) == [tok.cls_id, *body[:38], tok.sep_id], text
        assert tok.encode(text, 40, truncation="left") == [tok.cls_id, *body[-38:], tok.sep_id], text


def test_truncation_keeps_specials(tok: BertTokenizer) -> None:
    full = tok.encode("one two three four five six")
    assert tok.encode("one two three four five six", max_len=4) == [*full[:3], tok.sep_id]
    assert tok.encode("one two three four five six", max_len=4, truncation="left") == [tok.cls_id, *full[-3:]]
    assert tok.encode("one", max_len=50) == tok.encode("one")
    with pytest.raises(ValueError, match="max_len"):
        tok.encode("one", max_len=1)
    with pytest.raises(ValueError, match="truncation must be 'right' or 'left'"):
        tok.encode("one", max_len=3, truncation="middle")  # type: ignore[arg-type]


def test_from_vocab_and_cache(tmp_path) -> None:
    vocab = tmp_path / "vocab.txt"
    vocab.write_text("[PAD]\n[UNK]\n[CLS]\n[SEP]\nwalk\n##ing\n")
    small = BertTokenizer.from_vocab(vocab)
    assert small.encode("Walking run") == [2, 4, 5, 1, 3]
    assert default_tokenizer() is default_tokenizer()
    (tmp_path / "bad.txt").write_text("hello\n")
    with pytest.raises(ValueError, match=r"bad.txt: vocabulary lacks the special token \[UNK\]"):
        BertTokenizer.from_vocab(tmp_path / "bad.txt")
