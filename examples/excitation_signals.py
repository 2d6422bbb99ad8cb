"""
Excitation signals: multisine, PRBS and chirp
=============================================

Online estimates are only as good as the excitation. ``hopfield_id.signals`` offers the
signals MATLAB's ``idinput`` and ``chirp`` offer: a Schroeder-phased multisine (low crest
factor), a maximal-length pseudo-random binary sequence (PRBS) and a linear or
logarithmic chirp. Each is a [`Signal`][hopfield_id.signals.Signal]: a function of time
usable as a plant input or in a scenario file.
"""

# %%
# Three signals of the same amplitude
# -----------------------------------
import matplotlib.pyplot as plt
import numpy as np

from hopfield_id import PRBS, Chirp, Multisine, crest_factor

fs = 1000.0
t = np.arange(0.0, 8.191, 1.0 / fs)
signals = {
    "multisine": Multisine(frequencies=tuple(np.arange(1, 21) * 0.5), amplitudes=1.0),
    "PRBS": PRBS(order=10, clock_period=8e-3, amplitude=1.0),
    "chirp": Chirp(f0=0.5, f1=10.0, duration=8.0, amplitude=1.0),
}
values = {name: np.asarray(s(t), dtype=float).ravel() for name, s in signals.items()}
for name, x in values.items():
    print(f"{name:9s} crest factor {crest_factor(x):.3f}")

# %%
# Time signals and spectra
# ------------------------
fig, axes = plt.subplots(len(values), 2, figsize=(9, 7), layout="constrained")
for (name, x), (ax_t, ax_f) in zip(values.items(), axes, strict=True):
    ax_t.plot(t[:2000], x[:2000], lw=0.8)
    ax_t.set_ylabel(name)
    spectrum = np.abs(np.fft.rfft(x)) / len(x)
    freq = np.fft.rfftfreq(len(x), 1.0 / fs)
    ax_f.semilogy(freq[1:], spectrum[1:] + 1e-12, lw=0.6)
    ax_f.set_xlim(0, 60)
axes[-1, 0].set_xlabel("t [s]")
axes[-1, 1].set_xlabel("frequency [Hz]")
fig.suptitle("excitation signals: the first 2 s and the amplitude spectrum")
