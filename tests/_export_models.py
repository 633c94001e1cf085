"""Tiny random-weight checkpoints of the exported architectures, written with
``save_pretrained`` (CLIPSeg, SegFormer, CLIP), and a word-level tokenizer made with
``tokenizers`` saved beside them (tokenizer.json + tokenizer_config.json), so every exporter
runs from a local folder as it would from a downloaded one. Seeded; a few layers, small widths.
"""
from __future__ import annotations

import json
from pathlib import Path

from vlrc_eval.cityscapes import CLASSES

BOS, EOS, UNK = "<|startoftext|>", "<|endoftext|>", "[UNK]"
IMAGENET = {"image_mean": [0.485, 0.456, 0.406], "image_std": [0.229, 0.224, 0.225]}
CLIP = {"image_mean": [0.48145466, 0.4578275, 0.40821073],
        "image_std": [0.26862954, 0.26130258, 0.27577711]}


def write_preprocessor(folder: Path, stats: dict, size=None) -> Path:
    """preprocessor_config.json as transformers' image processors save it (the keys the
    exporters read: image_mean, image_std, size)."""
    data = {"do_normalize": True, "do_resize": True, "resample": 2,
            "rescale_factor": 1 / 255, **stats}
    if size is not None:
        data["size"] = size
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "preprocessor_config.json").write_text(json.dumps(data))
    return folder / "preprocessor_config.json"


def write_tokenizer(folder: Path, extra_words=()) -> Path:
    """A lower-casing word-level tokenizer over the Cityscapes prompts: ids 0 = [UNK],
    1 = bos, 2 = eos (also the pad token, as CLIP's), then the words."""
    from tokenizers import Tokenizer, normalizers, pre_tokenizers, processors
    from tokenizers.models import WordLevel

    words = []
    for text in ["a photo of a [CLASS].", *CLASSES, *extra_words, "pedestrian", "street"]:
        for w in text.lower().replace("[class]", " ").replace(".", " . ").split():
            if w not in words:
                words.append(w)
    vocab = {UNK: 0, BOS: 1, EOS: 2, **{w: i + 3 for i, w in enumerate(words)}}
    tok = Tokenizer(WordLevel(vocab, unk_token=UNK))
    tok.normalizer = normalizers.Lowercase()
    tok.pre_tokenizer = pre_tokenizers.Sequence([pre_tokenizers.WhitespaceSplit(),
                                                 pre_tokenizers.Punctuation()])
    tok.post_processor = processors.TemplateProcessing(
        single=f"{BOS} $A {EOS}", special_tokens=[(BOS, 1), (EOS, 2)])
    folder.mkdir(parents=True, exist_ok=True)
    tok.save(str(folder / "tokenizer.json"))
    (folder / "tokenizer_config.json").write_text(json.dumps({
        "tokenizer_class": "PreTrainedTokenizerFast", "bos_token": BOS, "eos_token": EOS,
        "unk_token": UNK, "pad_token": EOS, "model_max_length": 32}))
    return folder / "tokenizer.json"


def vocab_size(folder: Path) -> int:
    return len(json.loads((folder / "tokenizer.json").read_text())["model"]["vocab"])


def _text_config(vocab: int) -> dict:
    return dict(vocab_size=vocab, hidden_size=32, intermediate_size=64, num_hidden_layers=2,
                num_attention_heads=2, max_position_embeddings=32, bos_token_id=1,
                eos_token_id=2, pad_token_id=2)


def clipseg_checkpoint(folder: Path, image_size: int = 64, patch: int = 16) -> Path:
    """CLIPSeg with a 5-layer vision tower read at layers 1, 2, 3 (rd64 reads 3, 6, 9 of 12:
    the exporter must drop the unread layer), reduce_dim 16; like rd64 (vision config 224,
    processor 352) the processor's size (``image_size``) is larger than the vision config's
    (48), so the positional embeddings are resized; ImageNet mean/std, as rd64's processor."""
    import torch
    from transformers import CLIPSegConfig, CLIPSegForImageSegmentation

    torch.manual_seed(0)
    write_tokenizer(folder)
    config = CLIPSegConfig(
        text_config=_text_config(vocab_size(folder)),
        vision_config=dict(hidden_size=32, intermediate_size=64, num_hidden_layers=5,
                           num_attention_heads=2, image_size=48, patch_size=patch),
        projection_dim=24, extract_layers=[1, 2, 3], reduce_dim=16,
        decoder_num_attention_heads=2, decoder_intermediate_size=32, conditional_layer=0,
        use_complex_transposed_convolution=True)
    model = CLIPSegForImageSegmentation(config).eval()
    _randomise(model)
    model.save_pretrained(folder)
    write_preprocessor(folder, IMAGENET, {"height": image_size, "width": image_size})
    return folder


def segformer_checkpoint(folder: Path) -> Path:
    """SegFormer (MiT) with 4 stages of one block each, widths 8..32, 19 Cityscapes labels."""
    import torch
    from transformers import SegformerConfig, SegformerForSemanticSegmentation

    torch.manual_seed(0)
    config = SegformerConfig(
        num_channels=3, num_encoder_blocks=4, depths=[1, 1, 1, 1], sr_ratios=[8, 4, 2, 1],
        hidden_sizes=[8, 16, 24, 32], num_attention_heads=[1, 1, 2, 2], decoder_hidden_size=32,
        num_labels=19, id2label={i: c for i, c in enumerate(CLASSES)},
        label2id={c: i for i, c in enumerate(CLASSES)})
    model = SegformerForSemanticSegmentation(config).eval()
    _randomise(model)
    model.save_pretrained(folder)
    write_preprocessor(folder, IMAGENET, {"height": 1024, "width": 1024})
    return folder


def clip_checkpoint(folder: Path, act: str = "quick_gelu") -> Path:
    """CLIPModel with 3-layer towers, width 32, patch 16 at 64 px, projection 24."""
    import torch
    from transformers import CLIPConfig, CLIPModel

    torch.manual_seed(0)
    write_tokenizer(folder)
    text = _text_config(vocab_size(folder))
    text["hidden_act"] = act
    config = CLIPConfig(text_config=text,
                        vision_config=dict(hidden_size=32, intermediate_size=64,
                                           num_hidden_layers=3, num_attention_heads=2,
                                           image_size=64, patch_size=16, hidden_act=act),
                        projection_dim=24)
    model = CLIPModel(config).eval()
    _randomise(model)
    model.save_pretrained(folder)
    write_preprocessor(folder, CLIP, {"shortest_edge": 64})
    return folder


def _randomise(model) -> None:
    """Random weights of a fixed seed with some spread (initialisers leave many layers at
    zero or identity, which would hide a wrong graph)."""
    import torch

    g = torch.Generator().manual_seed(1)
    with torch.no_grad():
        for name, p in model.named_parameters():
            if p.ndim == 1 and ("norm" in name or "ln" in name) and name.endswith("weight"):
                p.copy_(1.0 + 0.1 * torch.randn(p.shape, generator=g))
            else:
                p.copy_(0.2 * torch.randn(p.shape, generator=g))
