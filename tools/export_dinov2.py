#!/usr/bin/env python3
"""Export DINOv2 ViT-B/14 with registers (`dinov2_vitb14_reg`, REFERENCE §1.4) as a TorchScript
extractor for `foundobj features project --extractor FILE`.

Needs internet once (torch hub downloads the code and weights) and torch; the project's setup
venv has torch: `~/.cache/foundobj/torch-2.13.0/venv/bin/python tools/export_dinov2.py`.

The exported module maps a normalised [B, 3, 952, 1260] batch (what foundobj feeds with its
default --input-size 1260x952 and ImageNet --mean/--std) to the `x_norm_patchtokens` feature
map [B, 768, 68, 90]. It is traced at that input size: keep --input-size at 1260x952.
"""

import argparse

import torch


class PatchFeatures(torch.nn.Module):
    """DINOv2's normalised patch tokens as a [B, C, h, w] map."""

    def __init__(self, model, patch):
        super().__init__()
        self.model = model
        self.patch = patch

    def forward(self, x):
        b, _, h, w = x.shape
        tokens = self.model.forward_features(x)["x_norm_patchtokens"]  # [B, h*w, C]
        gh, gw = h // self.patch, w // self.patch
        return tokens.reshape(b, gh, gw, -1).permute(0, 3, 1, 2).contiguous()


def main():
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", default="dinov2_vitb14_reg.pt", help="TorchScript file to write")
    parser.add_argument("--model", default="dinov2_vitb14_reg", help="torch hub model name")
    parser.add_argument("--width", type=int, default=1260, help="traced input width")
    parser.add_argument("--height", type=int, default=952, help="traced input height")
    args = parser.parse_args()

    model = torch.hub.load("facebookresearch/dinov2", args.model).eval()
    wrapped = PatchFeatures(model, model.patch_size).eval()
    example = torch.zeros(1, 3, args.height, args.width)
    with torch.no_grad():
        traced = torch.jit.trace(wrapped, example, check_trace=False)
        out = traced(example)
    traced.save(args.out)
    print(f"{args.out}: input [B, 3, {args.height}, {args.width}] -> {list(out.shape)}")


if __name__ == "__main__":
    main()
