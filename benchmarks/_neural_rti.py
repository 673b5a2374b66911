"""The NeuralRTI peer of benchmarks/angular.py: a per-capture autoencoder of the pixels' light responses.

Our reading of Dulecha, Fanni, Ponchio, Pellacini and Giachetti, "Neural reflectance transformation
imaging", The Visual Computer 36 (2020): an encoder MLP maps a pixel's values under the n training
lights (3 n numbers, RGB of each image) to a code of 9 numbers; a decoder MLP maps (code, light
direction (x, y)) to the pixel's RGB under that light. Both have 3 hidden layers of 50 units with ELU
activations (linear output layers). The codes are stored as 8 bits each (per-component minimum and
maximum over the pixels, 256 levels: 9 bytes a pixel); the decoder's float32 weights and the 9
(minimum, maximum) pairs are the format's shared data, counted in bytes a pixel like a model's basis.
Only the decoder and the codes are needed to relight: the encoder is dropped after training.

Training, fixed before any run (not tuned to the captures): values in the images' stored sRGB encoding
(linear values clipped to [0, 1] and sRGB-encoded, as the peers that read 8-bit images), mean squared
error over (pixel, training light) pairs, Adam (learning rate 1e-3, torch's defaults otherwise),
:func:`epochs` passes over at most :data:`TRAIN_PIXELS` pixels drawn once with the seed (every pixel
is then encoded; :data:`PAIRS` (pixel, light) pairs in all), ``BATCH_PAIRS // n`` pixels a step with
all their n training lights, torch's seed fixed. What differs from the paper, for the CPU time of a benchmark that trains once per fold (72
folds on psm): the paper trains on all pixels for more epochs; the pixel subset and the epoch count
here are ours.

torch is optional: without it the benchmark lists neural-rti as skipped.
"""

from __future__ import annotations

import numpy as np

from linbtf.color import srgb_decode, srgb_encode

#: Code size (the paper's 9 coefficients, 8 bits each).
CODE = 9
#: Hidden layers and their width, ELU activations (the paper's).
HIDDEN, WIDTH = 3, 50
#: (pixel, training light) pairs a step: ``BATCH_PAIRS // n`` pixels with all their n training lights.
BATCH_PAIRS = 8192
#: (pixel, training light) pairs seen in all, which sets the epochs: ``round(PAIRS / (pixels * n))``, at least 1
#: (44 epochs of 4,096 pixels at 11 lights, 4 of 2,752 pixels at 192).
PAIRS = 2_000_000
#: At most this many pixels train the autoencoder; all are encoded.
TRAIN_PIXELS = 4096
LEARNING_RATE = 1e-3


def epochs(pixels: int, lights: int) -> int:
    """Passes over the training pixels: :data:`PAIRS` pairs in all."""
    return max(1, round(PAIRS / (pixels * lights)))


def available() -> bool:
    try:
        import torch  # noqa: F401
    except ImportError:
        return False
    return True


def _mlp(torch, n_in, n_out):
    layers, width = [], n_in
    for _ in range(HIDDEN):
        layers += [torch.nn.Linear(width, WIDTH), torch.nn.ELU()]
        width = WIDTH
    layers.append(torch.nn.Linear(width, n_out))
    return torch.nn.Sequential(*layers)


def quantise(codes: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """8-bit codes (m, CODE) of float codes, with the per-component range they decode with."""
    lo, hi = codes.min(axis=0), codes.max(axis=0)
    hi = np.where(hi > lo, hi, lo + 1e-12)
    q = np.rint(255.0 * (codes - lo) / (hi - lo)).astype(np.uint8)
    return q, lo, hi


def neural_rti_predict(rgb, light, train, test, *, seed=0):
    """Linear RGB at the test lights of a NeuralRTI autoencoder trained on the training lights.

    Parameters
    ----------
    rgb : ndarray, shape (3, n, m)
        Linear RGB of every (light) row and pixel.
    light : ndarray, shape (n, 3)
        Unit light directions.
    train, test : ndarray of int
        Rows that train, rows predicted.
    seed : int

    Returns
    -------
    pred : ndarray, shape (len(test), m, 3)
        Linear RGB (sRGB-decoded from the decoder's clipped output).
    bytes_per_pixel : float
        9 code bytes plus the decoder's float32 weights and the codes' ranges over the m pixels.
    """
    import torch

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    s, m = train.size, rgb.shape[2]
    enc = srgb_encode(rgb[:, train]).astype(np.float32)  # (3, s, m), clipped to [0, 1]
    X = torch.from_numpy(np.ascontiguousarray(enc.transpose(2, 1, 0).reshape(m, 3 * s)))  # (m, 3s): RGB per light
    Y = X.view(m, s, 3)
    L = torch.from_numpy(light[train, :2].astype(np.float32))  # (s, 2)
    encoder, decoder = _mlp(torch, 3 * s, CODE), _mlp(torch, CODE + 2, 3)
    opt = torch.optim.Adam([*encoder.parameters(), *decoder.parameters()], lr=LEARNING_RATE)
    pixels = rng.permutation(m)[: min(m, TRAIN_PIXELS)]
    batch = max(1, BATCH_PAIRS // s)

    def decode(code, lights):  # (p, CODE), (s', 2) -> (p, s', 3)
        p, k = code.shape[0], lights.shape[0]
        z = torch.cat([code[:, None, :].expand(p, k, CODE), lights[None].expand(p, k, 2)], dim=2)
        return decoder(z)

    for _ in range(epochs(pixels.size, s)):
        order = pixels[rng.permutation(pixels.size)]
        for lo in range(0, order.size, batch):
            idx = torch.from_numpy(order[lo : lo + batch])
            loss = torch.mean((decode(encoder(X[idx]), L) - Y[idx]) ** 2)
            opt.zero_grad()
            loss.backward()
            opt.step()
    with torch.no_grad():
        codes = encoder(X).numpy().astype(np.float64)
        q, c_lo, c_hi = quantise(codes)
        dq = torch.from_numpy((c_lo + q * ((c_hi - c_lo) / 255.0)).astype(np.float32))
        out = decode(dq, torch.from_numpy(light[test, :2].astype(np.float32))).numpy()  # (m, q, 3)
    pred = srgb_decode(np.clip(out.astype(np.float64), 0.0, 1.0)).transpose(1, 0, 2)
    n_weights = sum(p.numel() for p in decoder.parameters())
    bytes_per_pixel = CODE + (4.0 * n_weights + 4.0 * 2 * CODE) / m
    return pred, float(bytes_per_pixel)
