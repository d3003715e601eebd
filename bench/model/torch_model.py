"""PyTorch peer of crates/vehpose-model (the same architecture, parameter for parameter).

Only for the benchmark: it consumes the same *prepared* inputs as the Rust model's `Batch`
(body-part windows, encodings, TRPE gather indices ...), so both sides time the network alone.
"""
import math

import torch
import torch.nn as nn
import torch.nn.functional as F

J3 = 45


class Attention(nn.Module):
    def __init__(self, d, heads, rel_buckets=None):
        super().__init__()
        self.heads = heads
        self.query = nn.Linear(d, d)
        self.key = nn.Linear(d, d)
        self.value = nn.Linear(d, d)
        self.output = nn.Linear(d, d)
        dh = d // heads
        self.rel = nn.Parameter(torch.randn(heads, rel_buckets, dh) / math.sqrt(dh)) if rel_buckets else None

    def split(self, x):
        b, n, d = x.shape
        return x.view(b, n, self.heads, d // self.heads).transpose(1, 2)

    def forward(self, xq, xkv, rel=None):
        b, n, d = xq.shape
        dh = d // self.heads
        q, k, v = self.split(self.query(xq)), self.split(self.key(xkv)), self.split(self.value(xkv))
        mask = None
        if self.rel is not None and rel is not None:
            index, segments = rel
            qe = q @ self.rel.transpose(1, 2).unsqueeze(0)  # [B,H,N,nb]
            bias = qe.gather(3, index)  # [B,H,N,G]
            parts, g = [], 0
            for agents, size in segments:
                bs = bias[..., g:g + agents]
                parts.append(bs.unsqueeze(4).expand(b, self.heads, n, agents, size).reshape(b, self.heads, n, agents * size))
                g += agents
            # softmax((QKᵀ + B)/√d) = softmax(QKᵀ/√d + B/√d)
            mask = torch.cat(parts, 3) / math.sqrt(dh) if len(parts) > 1 else parts[0] / math.sqrt(dh)
        out = F.scaled_dot_product_attention(q, k, v, attn_mask=mask)
        return self.output(out.transpose(1, 2).reshape(b, n, d))


class SbiBlock(nn.Module):
    def __init__(self, d, heads, d_ff, dropout, nb):
        super().__init__()
        self.attention = Attention(d, heads, nb)
        self.norm1 = nn.LayerNorm(d)
        self.ff1 = nn.Linear(d, d_ff)
        self.ff2 = nn.Linear(d_ff, d)
        self.norm2 = nn.LayerNorm(d)
        self.dropout = nn.Dropout(dropout)

    def forward(self, x, rel):
        x = self.norm1(x + self.dropout(self.attention(x, x, rel)))
        return self.norm2(x + self.dropout(self.ff2(F.relu(self.ff1(x)))))


class CrossFusion(nn.Module):
    def __init__(self, d, heads, dropout, nb):
        super().__init__()
        self.attention = Attention(d, heads, nb)
        self.norm = nn.LayerNorm(d)
        self.dropout = nn.Dropout(dropout)

    def forward(self, hp, hv, rel):
        return self.norm(hp + self.dropout(self.attention(hp, hv, rel)))


class DecoderLayer(nn.Module):
    def __init__(self, d, heads, d_ff, dropout):
        super().__init__()
        self.self_attention = Attention(d, heads)
        self.norm1 = nn.LayerNorm(d)
        self.cross_attention = Attention(d, heads)
        self.norm2 = nn.LayerNorm(d)
        self.ff1 = nn.Linear(d, d_ff)
        self.ff2 = nn.Linear(d_ff, d)
        self.norm3 = nn.LayerNorm(d)
        self.dropout = nn.Dropout(dropout)

    def forward(self, q, mem):
        q = self.norm1(q + self.dropout(self.self_attention(q, q)))
        q = self.norm2(q + self.dropout(self.cross_attention(q, mem)))
        return self.norm3(q + self.dropout(self.ff2(F.relu(self.ff1(q)))))


class VehPose(nn.Module):
    """variant: 'tbiformer' | 'vehicle-center' | 'no-trpe' | 'full'."""

    def __init__(self, variant="full", t_out=25, n_out=25, kernel=10, d=128, heads=8, d_ff=1024,
                 blocks=2, decoder_layers=1, dropout=0.2, nb=10):
        super().__init__()
        self.variant, self.d, self.t_out, self.n_out = variant, d, t_out, n_out
        bound = 1 / math.sqrt(9 * kernel)
        self.part_weight = nn.Parameter(torch.empty(5, 9 * kernel, d).uniform_(-bound, bound))
        self.part_bias = nn.Parameter(torch.empty(5, d).uniform_(-bound, bound))
        self.center_embedding = nn.Linear(3 * kernel, d) if variant == "vehicle-center" else None
        self.blocks = nn.ModuleList([SbiBlock(d, heads, d_ff, dropout, nb) for _ in range(blocks)])
        branch = variant in ("no-trpe", "full")
        self.veh_fc1 = nn.Linear(3 * kernel, d) if branch else None
        self.veh_fc2 = nn.Linear(d, d) if branch else None
        self.fusion = CrossFusion(d, heads, dropout, nb if variant == "full" else None) if branch else None
        self.query_embedding = nn.Linear(J3 * kernel, d)
        self.decoder = nn.ModuleList([DecoderLayer(d, heads, d_ff, dropout) for _ in range(decoder_layers)])
        self.head1 = nn.Linear(d, d)
        self.head2 = nn.Linear(d, n_out * J3)
        # IDCT and cumsum∘IDCT, [n_out, 2·T_out]
        t, n = t_out, n_out
        tt = torch.arange(t, dtype=torch.float64)
        rows = []
        for k in range(n):
            s = math.sqrt(1 / t) if k == 0 else math.sqrt(2 / t)
            rows.append(s * torch.cos(math.pi * (tt + 0.5) * k / t))
        c = torch.stack(rows)
        self.register_buffer("synthesis", torch.cat([c, c.cumsum(1)], 1).float())

    def forward(self, x):
        b, p = x["batch"], x["persons"]
        bp, parts, l, _ = x["part_windows"].shape
        h = (x["part_windows"] @ self.part_weight.unsqueeze(0) + self.part_bias.view(1, parts, 1, -1))
        h = h.reshape(b, p * parts * l, self.d) + x["ped_encoding"]
        if self.center_embedding is not None and x.get("center_windows") is not None:
            h = torch.cat([h, self.center_embedding(x["center_windows"]) + x["center_encoding"]], 1)
        for blk in self.blocks:
            h = blk(h, x["self_rel"])
        mem = h
        if self.fusion is not None and x.get("vehicle_windows") is not None:
            hv = self.veh_fc2(F.relu(self.veh_fc1(x["vehicle_windows"]) + x["vehicle_encoding"]))
            mem = self.fusion(h, hv, x.get("cross_rel"))
        q = self.query_embedding(x["query_input"]) + x["query_encoding"]
        for layer in self.decoder:
            q = layer(q, mem)
        coef = self.head2(F.relu(self.head1(q)))
        coef = coef.reshape(b * p, self.n_out, J3).transpose(1, 2)
        out = (coef @ self.synthesis.unsqueeze(0)).transpose(1, 2)
        t = self.t_out
        disp = out[:, :t].reshape(b, p, t, J3)
        pos = out[:, t:].reshape(b, p, t, J3) + x["last_pose"].unsqueeze(2)
        return disp, pos


def mpjpe_displacement_loss(pred, target):
    b, p, t, _ = pred.shape
    d = (pred - target).view(b, p, t, 15, 3)
    return (d.square().sum(4) + 1e-12).sqrt().mean()


def random_inputs(variant, b, p, k, t_in=50, t_out=25, kernel=10, d=128, heads=8, grouping=12, nb=10):
    """Prepared inputs with the shapes of the Rust `Batch` (values random: the benchmark times
    the network only)."""
    g = torch.Generator().manual_seed(0)
    l = t_in - 1 - kernel + 1
    n = p * 5 * l
    centers = variant == "vehicle-center" and k > 0
    branch = variant in ("no-trpe", "full") and k > 0
    agents = p + (k if centers else 0)
    nq = n + (k * l if centers else 0)
    x = {
        "batch": b, "persons": p,
        "part_windows": torch.randn(b * p, 5, l, 9 * kernel, generator=g) * 0.05,
        "ped_encoding": torch.randn(b, n, d, generator=g),
        "query_input": torch.randn(b, p, J3 * kernel, generator=g) * 0.05,
        "query_encoding": torch.randn(b, p, d, generator=g),
        "last_pose": torch.randn(b, p, J3, generator=g),
        "target": torch.randn(b, p, t_out, J3, generator=g) * 0.05,
    }
    segs = [(p, 5 * l)] + ([(k, l)] if centers else [])
    x["self_rel"] = (torch.randint(0, nb, (b, 1, nq, agents), generator=g).expand(b, heads, nq, agents).contiguous(), segs)
    if centers:
        x["center_windows"] = torch.randn(b, k * l, 3 * kernel, generator=g) * 0.05
        x["center_encoding"] = torch.randn(b, k * l, d, generator=g)
    if branch:
        u = k * grouping * l
        x["vehicle_windows"] = torch.randn(b, u, 3 * kernel, generator=g) * 0.05
        x["vehicle_encoding"] = torch.randn(b, u, d, generator=g)
        if variant == "full":
            x["cross_rel"] = (torch.randint(0, nb, (b, 1, n, k), generator=g).expand(b, heads, n, k).contiguous(), [(k, grouping * l)])
    return x
