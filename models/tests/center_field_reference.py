"""PyTorch statement of foundobj's centre-field network, for the tensor-layout test.

The encoder is TRELLIS's SparseStructureEncoder (trellis/models/sparse_structure_vae.py:
ResBlock3d, DownsampleBlock3d with mode="conv", ChannelLayerNorm32) without its out_layer;
the decoder is REFERENCE §3.3. Usage: python center_field_reference.py WEIGHTS INPUTS OUT
(safetensors files; OUT gets the field as raw little-endian float32). Needs torch only.
"""
import json
import math
import struct
import sys

import torch
import torch.nn as nn
import torch.nn.functional as F

DTYPES = {"F32": torch.float32, "F16": torch.float16, "I64": torch.int64}


def read_safetensors(path):
    with open(path, "rb") as f:
        data = f.read()
    (n,) = struct.unpack("<Q", data[:8])
    header = json.loads(data[8 : 8 + n])
    meta = header.pop("__metadata__", {})
    body = data[8 + n :]
    out = {}
    for name, info in header.items():
        s, e = info["data_offsets"]
        t = torch.frombuffer(bytearray(body[s:e]), dtype=DTYPES[info["dtype"]])
        out[name] = t.reshape(info["shape"]).clone()
    return out, meta


class LayerNorm32(nn.LayerNorm):
    def forward(self, x):
        return super().forward(x.float()).type(x.dtype)


class ChannelLayerNorm32(LayerNorm32):
    def forward(self, x):
        DIM = x.dim()
        x = x.permute(0, *range(2, DIM), 1).contiguous()
        x = super().forward(x)
        x = x.permute(0, DIM - 1, *range(1, DIM - 1)).contiguous()
        return x


class ResBlock3d(nn.Module):
    def __init__(self, channels, eps):
        super().__init__()
        self.norm1 = ChannelLayerNorm32(channels, eps=eps)
        self.norm2 = ChannelLayerNorm32(channels, eps=eps)
        self.conv1 = nn.Conv3d(channels, channels, 3, padding=1)
        self.conv2 = nn.Conv3d(channels, channels, 3, padding=1)
        self.skip_connection = nn.Identity()

    def forward(self, x):
        h = self.conv1(F.silu(self.norm1(x)))
        h = self.conv2(F.silu(self.norm2(h)))
        return h + self.skip_connection(x)


class DownsampleBlock3d(nn.Module):
    def __init__(self, cin, cout):
        super().__init__()
        self.conv = nn.Conv3d(cin, cout, 2, stride=2)

    def forward(self, x):
        return self.conv(x)


class SparseStructureEncoder(nn.Module):
    def __init__(self, channels, num_res_blocks, num_middle, eps):
        super().__init__()
        self.input_layer = nn.Conv3d(1, channels[0], 3, padding=1)
        self.blocks = nn.ModuleList()
        for i, ch in enumerate(channels):
            self.blocks.extend([ResBlock3d(ch, eps) for _ in range(num_res_blocks)])
            if i < len(channels) - 1:
                self.blocks.append(DownsampleBlock3d(ch, channels[i + 1]))
        self.middle_block = nn.Sequential(*[ResBlock3d(channels[-1], eps) for _ in range(num_middle)])

    def forward(self, x):
        h = self.input_layer(x)
        for b in self.blocks:
            h = b(h)
        return self.middle_block(h)


class FourierEmbedder(nn.Module):
    def __init__(self, num_freqs):
        super().__init__()
        self.register_buffer("frequencies", (2.0 ** torch.arange(num_freqs).float()) * math.pi, persistent=False)

    def forward(self, x):
        embed = (x[..., None] * self.frequencies).view(*x.shape[:-1], -1)
        return torch.cat([x, embed.sin(), embed.cos()], dim=-1)


class MultiHeadRMSNorm(nn.Module):
    def __init__(self, dim, heads):
        super().__init__()
        self.scale = dim**0.5
        self.gamma = nn.Parameter(torch.ones(heads, dim))

    def forward(self, x):  # [B, N, H, dh]
        return F.normalize(x.float(), dim=-1) * self.gamma * self.scale


class Attn(nn.Module):
    def __init__(self, w):
        super().__init__()
        self.to_qkv = nn.Linear(w, 3 * w)
        self.to_out = nn.Linear(w, w)


class Mlp(nn.Module):
    def __init__(self, w, hidden):
        super().__init__()
        self.fc1 = nn.Linear(w, hidden)
        self.fc2 = nn.Linear(hidden, w)


class TransformerBlock(nn.Module):
    def __init__(self, w, heads, hidden):
        super().__init__()
        self.heads = heads
        self.attn = Attn(w)
        self.mlp = Mlp(w, hidden)
        self.norm = nn.LayerNorm(w, elementwise_affine=False, eps=1e-6)

    def forward(self, x):
        b, t, w = x.shape
        qkv = self.attn.to_qkv(self.norm(x)).view(b, t, 3, self.heads, w // self.heads)
        q, k, v = (qkv[:, :, i].transpose(1, 2) for i in range(3))
        h = F.scaled_dot_product_attention(q, k, v).transpose(1, 2).reshape(b, t, w)
        x = x + self.attn.to_out(h)
        return x + self.mlp.fc2(F.gelu(self.mlp.fc1(self.norm(x)), approximate="tanh"))


class Cross(nn.Module):
    def __init__(self, w, heads):
        super().__init__()
        self.to_q = nn.Linear(w, w)
        self.to_kv = nn.Linear(w, 2 * w)
        self.q_norm = MultiHeadRMSNorm(w // heads, heads)
        self.k_norm = MultiHeadRMSNorm(w // heads, heads)
        self.to_out = nn.Linear(w, w)


class Decoder(nn.Module):
    def __init__(self, c, w, heads, blocks, ratio, freqs, side, head="offset"):
        super().__init__()
        self.gated = head == "gated-centre"
        fd = 3 + 6 * freqs
        self.heads, self.side = heads, side
        self.fourier = FourierEmbedder(freqs)
        self.latent_proj = nn.Linear(c, w)
        self.latent_pos = nn.Linear(fd, w)
        self.blocks = nn.ModuleList([TransformerBlock(w, heads, w * ratio) for _ in range(blocks)])
        self.query_embed = nn.Linear(fd, w)
        self.cross = Cross(w, heads)
        self.head_norm = nn.LayerNorm(w)
        self.head = nn.Linear(w, 4 if self.gated else 3)

    def keys_values(self, latent):
        """latent [B, C, S, S, S] -> the cross-attention's normalised keys and values [B, S^3, H, dh]."""
        b = latent.shape[0]
        s = self.side
        r = (torch.arange(s).float() + 0.5) / s - 0.5
        centres = torch.stack(torch.meshgrid(r, r, r, indexing="ij"), -1).view(-1, 3)
        x = self.latent_proj(latent.flatten(2).transpose(1, 2)) + self.latent_pos(self.fourier(centres))
        for blk in self.blocks:
            x = blk(x)
        dh = x.shape[-1] // self.heads
        kv = self.cross.to_kv(x).view(b, -1, 2, self.heads, dh)
        return self.cross.k_norm(kv[:, :, 0]), kv[:, :, 1]

    def query(self, k, v, queries):
        """The field at queries [B, N, 3], each attending to its own sample's keys and values."""
        b, n = queries.shape[:2]
        w = self.cross.to_q.out_features
        dh = w // self.heads
        q = self.cross.to_q(self.query_embed(self.fourier(queries))).view(b, n, self.heads, dh)
        q = self.cross.q_norm(q)
        h = F.scaled_dot_product_attention(q.transpose(1, 2), k.transpose(1, 2), v.transpose(1, 2))
        h = self.cross.to_out(h.transpose(1, 2).reshape(b, n, w))
        out = self.head(F.silu(self.head_norm(h)))
        if self.gated:  # c(p) = sigmoid(s) * (p - centre)
            return torch.sigmoid(out[..., 3:]) * (queries - out[..., :3])
        return out

    def forward(self, latent, queries):
        return self.query(*self.keys_values(latent), queries)


class CenterField(nn.Module):
    def __init__(self, cfg):
        super().__init__()
        ch = cfg["channels"]
        self.encoder = SparseStructureEncoder(ch, cfg["blocks_per_level"], cfg["middle_blocks"], cfg["channel_norm_eps"])
        side = cfg["grid"] >> (len(ch) - 1)
        self.decoder = Decoder(ch[-1], cfg["width"], cfg["heads"], cfg["attention_blocks"], cfg["mlp_ratio"], cfg["fourier_freqs"], side, cfg.get("head", "offset"))

    def forward(self, occ, queries):
        return self.decoder(self.encoder(occ), queries)


def load(path):
    """The network of a foundobj centre-field checkpoint (config from its metadata)."""
    weights, meta = read_safetensors(path)
    cfg = json.loads(meta["center_field_config"])
    net = CenterField(cfg)
    state = {("decoder." + k[len("decoder."):] if k.startswith("decoder.") else "encoder." + k): v for k, v in weights.items()}
    net.load_state_dict(state, strict=True)
    return net


def main():
    net = load(sys.argv[1])
    inputs, _ = read_safetensors(sys.argv[2])
    with torch.no_grad():
        out = net(inputs["occupancy"], inputs["queries"]).float().contiguous()
    with open(sys.argv[3], "wb") as f:
        f.write(struct.pack("<%df" % out.numel(), *out.flatten().tolist()))


if __name__ == "__main__":
    main()
