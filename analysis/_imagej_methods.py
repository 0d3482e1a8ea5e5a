"""ImageJ's Auto Threshold methods (1.53t ``ij.process.AutoThresholder``), line for line.

Each method maps a 256-bin histogram (a list of Java ``int`` counts) to ImageJ's level (0..255, or
−1 where ImageJ's method fails); :data:`METHODS` names them as :data:`analysis.IMAGEJ_METHODS` does.
The loops mirror ImageJ's Java on purpose, Java's integer arithmetic included (``isodata`` and
``minerror`` sum in 32-bit ints), so that every level equals ImageJ's. The histogram, the level →
value rule and the public functions are in :mod:`analysis._threshold`.
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["METHODS", "INT_MAX", "java_round"]

INT_MAX = 2**31 - 1
_DBL_EPS = 2.220446049250313e-16


# ----------------------------------------------------------------------------- Java arithmetic
def _i32(x: int) -> int:
    """Wrap a Python int to Java's 32-bit ``int``."""
    return (int(x) + 2**31) % 2**32 - 2**31


def _jint(x: float) -> int:
    """Java's ``(int)`` of a double: truncation towards zero, NaN → 0, saturating."""
    if math.isnan(x):
        return 0
    if x >= INT_MAX:
        return INT_MAX
    if x <= -2**31:
        return -2**31
    return int(x)


def _jround(x: float) -> int:
    """Java's ``Math.round`` (to ``long``): ``floor(x + 0.5)``, NaN → 0."""
    if math.isnan(x):
        return 0
    if math.isinf(x):
        return INT_MAX if x > 0 else -2**31
    return int(math.floor(x + 0.5))


def _jdiv(a: int, b: int) -> int:
    """Java's integer division (truncates towards zero)."""
    q = abs(a) // abs(b)
    return q if (a >= 0) == (b >= 0) else -q


# ----------------------------------------------------------------------------- the methods
def _default(h):
    data2 = list(h)
    mode = max_count = 0
    for i, c in enumerate(data2):
        if c > max_count:
            max_count, mode = c, i
    max_count2 = 0
    for i, c in enumerate(data2):
        if c > max_count2 and i != mode:
            max_count2 = c
    if max_count > max_count2 * 2 and max_count2 != 0:
        data2[mode] = _jint(max_count2 * 1.5)
    return _ij_isodata(data2)


def _ij_isodata(h):
    data = list(h)
    data[0] = 0  # ImageJ leaves out the end bins ("erased areas")
    data[-1] = 0
    mx = len(data) - 1
    lo = 0
    while data[lo] == 0 and lo < mx:
        lo += 1
    hi = mx
    while data[hi] == 0 and hi > 0:
        hi -= 1
    if lo >= hi:
        return len(data) // 2
    moving = lo
    while True:
        s1 = s2 = s3 = s4 = 0.0
        for i in range(lo, moving + 1):
            s1 += float(i) * data[i]
            s2 += data[i]
        for i in range(moving + 1, hi + 1):
            s3 += float(i) * data[i]
            s4 += data[i]
        result = _ddiv(_ddiv(s1, s2) + _ddiv(s3, s4), 2.0)
        moving += 1
        if not ((moving + 1) <= result and moving < hi - 1):
            break
    return _jround(result)


def _ddiv(a: float, b: float) -> float:
    """Java's double division (x/0 → ±inf or NaN, no exception)."""
    if b == 0:
        return math.nan if a == 0 or math.isnan(a) else math.copysign(math.inf, a)
    return a / b


def _huang(h):
    first = next((i for i in range(256) if h[i] != 0), 0)
    last = next((i for i in range(255, first - 1, -1) if h[i] != 0), 255)
    term = _ddiv(1.0, float(last - first))
    mu0 = [0.0] * 256
    sp = npix = 0.0
    for i in range(first, 256):
        sp += float(i) * h[i]
        npix += h[i]
        mu0[i] = _ddiv(sp, npix)
    mu1 = [0.0] * 256
    sp = npix = 0.0
    for i in range(last, 0, -1):
        sp += float(i) * h[i]
        npix += h[i]
        mu1[i - 1] = _ddiv(sp, npix)
    thr, min_ent = -1, 1.7976931348623157e308
    log = math.log
    for it in range(256):
        ent = 0.0
        m = mu0[it]
        for i in range(it + 1):
            mu = 1.0 / (1.0 + term * abs(i - m))
            if not (mu < 1e-06 or mu > 0.999999):
                ent += h[i] * (-mu * log(mu) - (1.0 - mu) * log(1.0 - mu))
        m = mu1[it]
        for i in range(it + 1, 256):
            mu = 1.0 / (1.0 + term * abs(i - m))
            if not (mu < 1e-06 or mu > 0.999999):
                ent += h[i] * (-mu * log(mu) - (1.0 - mu) * log(1.0 - mu))
        if ent < min_ent:
            min_ent, thr = ent, it
    return thr


def _bimodal(y) -> bool:
    y = np.asarray(y)
    modes = int(np.count_nonzero((y[:-2] < y[1:-1]) & (y[2:] < y[1:-1])))
    return modes == 2


def _intermodes(h):
    nz = [i for i in range(256) if h[i] > 0]
    lo, hi = nz[0], nz[-1]
    hist = np.array(h[lo:hi + 1], dtype=np.float64)
    it = 0
    while not _bimodal(hist):
        if hist.size == 1:
            return -1
        prev = np.concatenate([[0.0], hist[:-2]])
        new = hist.copy()
        new[:-1] = (prev + hist[:-1] + hist[1:]) / 3
        new[-1] = (hist[-2] + hist[-1]) / 3
        hist = new
        it += 1
        if it > 10000:
            return -1
    i = np.arange(1, hist.size - 1)
    peaks = i[(hist[:-2] < hist[1:-1]) & (hist[2:] < hist[1:-1])]
    return int(math.floor(int(peaks.sum()) / 2.0)) + lo


def _isodata(h):
    g = 0
    for i in range(1, 256):
        if h[i] > 0:
            g = i + 1
            break
    while True:
        lsum = totl = 0
        for i in range(g):
            totl = _i32(totl + h[i])
            lsum = _i32(lsum + _i32(h[i] * i))
        hsum = toth = 0.0
        for i in range(g + 1, 256):
            toth += h[i]
            hsum += float(h[i]) * i
        if totl > 0 and toth > 0:
            lmean = _jdiv(lsum, totl)  # ImageJ divides two ints here
            if g == _jint(_jround((lmean + hsum / toth) / 2.0)):
                break
        g += 1
        if g > 254:
            return -1
    return g


def _li(h):
    num = 0.0
    for c in h:
        num += c
    mean = 0.0
    for i in range(1, 256):
        mean += float(i) * h[i]
    mean /= num
    new = mean
    while True:
        old = new
        thr = _jint(old + 0.5)
        sb = nb = 0.0
        for i in range(0, min(thr, 255) + 1):
            sb += float(i) * h[i]
            nb += h[i]
        mb = 0.0 if nb == 0 else sb / nb
        so = no = 0.0
        for i in range(thr + 1, 256):
            so += float(i) * h[i]
            no += h[i]
        mo = 0.0 if no == 0 else so / no
        temp = _ddiv(mb - mo, _jlog(mb) - _jlog(mo))
        new = float(_jint(temp - 0.5)) if temp < -_DBL_EPS else float(_jint(temp + 0.5))
        if not abs(new - old) > 0.5:
            return thr


def _jlog(x: float) -> float:
    if x > 0:
        return math.log(x)
    return -math.inf if x == 0 else math.nan


def _cumulative(h):
    total = 0.0
    for c in h:
        total += c
    norm = [c / total for c in h]
    p1 = [0.0] * 256
    p2 = [0.0] * 256
    p1[0] = norm[0]
    p2[0] = 1.0 - p1[0]
    for i in range(1, 256):
        p1[i] = p1[i - 1] + norm[i]
        p2[i] = 1.0 - p1[i]
    first = next((i for i in range(256) if not abs(p1[i]) < _DBL_EPS), 0)
    last = next((i for i in range(255, first - 1, -1) if not abs(p2[i]) < _DBL_EPS), 255)
    return norm, p1, p2, first, last


def _max_entropy_level(h, norm, p1, p2, first, last, start_thr, start_max):
    thr, max_ent = start_thr, start_max
    log = math.log
    for it in range(first, last + 1):
        eb = 0.0
        for i in range(it + 1):
            if h[i] != 0:
                eb -= (norm[i] / p1[it]) * log(norm[i] / p1[it])
        eo = 0.0
        for i in range(it + 1, 256):
            if h[i] != 0:
                eo -= (norm[i] / p2[it]) * log(norm[i] / p2[it])
        tot = eb + eo
        if max_ent < tot:
            max_ent, thr = tot, it
    return thr


def _maxentropy(h):
    norm, p1, p2, first, last = _cumulative(h)
    return _max_entropy_level(h, norm, p1, p2, first, last, -1, 4.9e-324)  # Double.MIN_VALUE


def _mean(h):
    tot = s = 0.0
    for i in range(256):
        tot += h[i]
        s += float(i) * h[i]
    return int(math.floor(s / tot))


def _partial(h, j, power):
    j = min(j, len(h) - 1)
    x = 0.0
    for i in range(j + 1):
        x += h[i] if power == 0 else _i32(i * h[i]) if power == 1 else _i32(i * i * h[i])
    return x


def _minerror(h):
    thr = _mean(h)
    prev = -2
    n = len(h) - 1
    a_n, b_n, c_n = _partial(h, n, 0), _partial(h, n, 1), _partial(h, n, 2)
    for _ in range(10000):  # ImageJ has no cap; a cycle would hang it
        if thr == prev:
            break
        a, b, c = _partial(h, thr, 0), _partial(h, thr, 1), _partial(h, thr, 2)
        mu = _ddiv(b, a)
        nu = _ddiv(b_n - b, a_n - a)
        p = _ddiv(a, a_n)
        q = _ddiv(a_n - a, a_n)
        sigma2 = _ddiv(c, a) - mu * mu
        tau2 = _ddiv(c_n - c, a_n - a) - nu * nu
        w0 = _ddiv(1.0, sigma2) - _ddiv(1.0, tau2)
        w1 = _ddiv(mu, sigma2) - _ddiv(nu, tau2)
        arg = _ddiv(sigma2 * (q * q), tau2 * (p * p))
        w2 = _ddiv(mu * mu, sigma2) - _ddiv(nu * nu, tau2) + (math.log10(arg) if arg > 0 else
                                                               (-math.inf if arg == 0 else math.nan))
        sq = w1 * w1 - w0 * w2
        if sq < 0:
            return thr
        prev = thr
        temp = _ddiv(w1 + math.sqrt(sq), w0) if not math.isnan(sq) else math.nan
        if math.isnan(temp):
            thr = prev
        else:
            thr = int(math.floor(temp)) if math.isfinite(temp) else _jint(temp)
    return thr


def _minimum(h):
    y = np.array(h, dtype=np.float64)
    it = 0
    while not _bimodal(y):
        t = np.empty_like(y)
        t[1:-1] = (y[:-2] + y[1:-1] + y[2:]) / 3
        t[0] = (y[0] + y[1]) / 3
        t[-1] = (y[-2] + y[-1]) / 3
        y = t
        it += 1
        if it > 10000:
            return -1
    for i in range(1, 255):
        if y[i - 1] > y[i] and y[i + 1] >= y[i]:
            return i
    return -1


def _moments(h):
    total = 0.0
    for c in h:
        total += c
    histo = [c / total for c in h]
    m0, m1, m2, m3 = 1.0, 0.0, 0.0, 0.0
    for i in range(256):
        di = float(i)
        m1 += di * histo[i]
        m2 += di * di * histo[i]
        m3 += di * di * di * histo[i]
    cd = m0 * m2 - m1 * m1
    c0 = _ddiv(-m2 * m2 + m1 * m3, cd)
    c1 = _ddiv(m0 * -m3 + m2 * m1, cd)
    disc = c1 * c1 - 4.0 * c0
    root = math.sqrt(disc) if disc >= 0 else math.nan
    z0 = 0.5 * (-c1 - root)
    z1 = 0.5 * (-c1 + root)
    p0 = _ddiv(z1 - m1, z1 - z0)
    s = 0.0
    for i in range(256):
        s += histo[i]
        if s > p0:
            return i
    return -1


def _otsu(h):
    S = N = 0.0
    for k in range(256):
        S += float(k) * h[k]
        N += h[k]
    Sk = 0.0
    N1 = float(h[0])
    bcv_max = 0.0
    k_star = 0
    for k in range(1, 255):
        Sk += float(k) * h[k]
        N1 += h[k]
        denom = N1 * (N - N1)
        if denom != 0:
            num = (N1 / N) * S - Sk
            bcv = (num * num) / denom
        else:
            bcv = 0.0
        if bcv >= bcv_max:
            bcv_max, k_star = bcv, k
    return k_star


def _percentile(h):
    total = _partial(h, 255, 0)
    thr, temp = -1, 1.0
    for i in range(256):
        a = abs(_ddiv(_partial(h, i, 0), total) - 0.5)
        if a < temp:
            temp, thr = a, i
    return thr


def _renyi(h):
    norm, p1, p2, first, last = _cumulative(h)
    t2 = _max_entropy_level(h, norm, p1, p2, first, last, 0, 0.0)
    log, sqrt = math.log, math.sqrt

    def renyi(alpha):
        term = 1.0 / (1.0 - alpha)
        thr, max_ent = 0, 0.0
        for it in range(first, last + 1):
            eb = eo = 0.0
            if alpha == 0.5:
                for i in range(it + 1):
                    eb += sqrt(_ddiv(norm[i], p1[it]))
                for i in range(it + 1, 256):
                    eo += sqrt(_ddiv(norm[i], p2[it]))
            else:
                for i in range(it + 1):
                    eb += _ddiv(norm[i] * norm[i], p1[it] * p1[it])
                for i in range(it + 1, 256):
                    eo += _ddiv(norm[i] * norm[i], p2[it] * p2[it])
            prod = eb * eo
            tot = term * (log(prod) if prod > 0.0 else 0.0)
            if tot > max_ent:
                max_ent, thr = tot, it
        return thr

    t1, t3 = renyi(0.5), renyi(2.0)
    if t2 < t1:
        t1, t2 = t2, t1
    if t3 < t2:
        t2, t3 = t3, t2
    if t2 < t1:
        t1, t2 = t2, t1
    if abs(t1 - t2) <= 5:
        b1, b2, b3 = (1, 2, 1) if abs(t2 - t3) <= 5 else (0, 1, 3)
    else:
        b1, b2, b3 = (3, 1, 0) if abs(t2 - t3) <= 5 else (1, 2, 1)
    omega = p1[t3] - p1[t1]
    return _jint(t1 * (p1[t1] + 0.25 * omega * b1) + 0.25 * t2 * omega * b2 + t3 * (p2[t3] + 0.25 * omega * b3))


def _shanbhag(h):
    norm, p1, p2, first, last = _cumulative(h)
    thr, min_ent = -1, 1.7976931348623157e308
    for it in range(first, last + 1):
        eb = 0.0
        term = _ddiv(0.5, p1[it])
        for i in range(1, it + 1):
            eb -= norm[i] * _jlog(1.0 - term * p1[i - 1])
        eb *= term
        eo = 0.0
        term = _ddiv(0.5, p2[it])
        for i in range(it + 1, 256):
            eo -= norm[i] * _jlog(1.0 - term * p2[i])
        eo *= term
        tot = abs(eb - eo)
        if tot < min_ent:
            min_ent, thr = tot, it
    return thr


def _triangle(h):
    data = list(h)
    lo = next((i for i in range(256) if data[i] > 0), 0)
    if lo > 0:
        lo -= 1  # the line runs to the empty bin beside the histogram
    lo2 = next((i for i in range(255, 0, -1) if data[i] > 0), 0)
    if lo2 < 255:
        lo2 += 1
    mx, dmax = 0, 0
    for i in range(256):
        if data[i] > dmax:
            mx, dmax = i, data[i]
    inverted = (mx - lo) < (lo2 - mx)
    if inverted:
        data.reverse()
        lo, mx = 255 - lo2, 255 - mx
    if lo == mx:
        return lo
    nx = float(data[mx])
    ny = float(lo - mx)
    d = math.sqrt(nx * nx + ny * ny)
    nx /= d
    ny /= d
    d = nx * lo + ny * data[lo]
    split, dist = lo, 0.0
    for i in range(lo + 1, mx + 1):
        nd = nx * i + ny * data[i] - d
        if nd > dist:
            split, dist = i, nd
    split -= 1
    return 255 - split if inverted else split


def _yen(h):
    norm, p1, _, _, _ = _cumulative(h)
    p1sq = [0.0] * 256
    p2sq = [0.0] * 256
    p1sq[0] = norm[0] * norm[0]
    for i in range(1, 256):
        p1sq[i] = p1sq[i - 1] + norm[i] * norm[i]
    for i in range(254, -1, -1):
        p2sq[i] = p2sq[i + 1] + norm[i + 1] * norm[i + 1]
    thr, max_crit = -1, 4.9e-324
    for it in range(256):
        a = p1sq[it] * p2sq[it]
        b = p1[it] * (1.0 - p1[it])
        crit = -1.0 * (math.log(a) if a > 0.0 else 0.0) + 2 * (math.log(b) if b > 0.0 else 0.0)
        if crit > max_crit:
            max_crit, thr = crit, it
    return thr


#: Method name (ImageJ's, lower case) → level of a 256-int histogram.
METHODS = {"default": _default, "huang": _huang, "intermodes": _intermodes, "isodata": _isodata,
           "ij_isodata": _ij_isodata, "li": _li, "maxentropy": _maxentropy, "mean": _mean, "minerror": _minerror,
           "minimum": _minimum, "moments": _moments, "otsu": _otsu, "percentile": _percentile,
           "renyientropy": _renyi, "shanbhag": _shanbhag, "triangle": _triangle, "yen": _yen}


java_round = _jround  # the level → value rule of 16-bit stacks rounds as Java does
