"""A compiled reader and writer of the usual JSON pose document (numba), for large documents.

It reads a list of BOP records, a ``scene_gt.json`` mapping or a
``{"poses": [...]}`` body straight into arrays, without a Python object per
record. Later it writes the converted document in orjson's own layout, so the
bytes are those that :mod:`pimech.poseio.records` writes from parsed records.

It takes only documents it can read exactly as the general path reads them.
That excludes strings with escapes or non-ASCII bytes, values other than whole
numbers, plain strings, ``true``, ``false`` and ``null`` beside the two pose
arrays, pose arrays that are not flat, repeated keys, and numbers of more than
19 significant digits or near the ends of the float range. For anything else it
answers "not mine" (:data:`NOT_MINE`), and the general path (orjson, then the
records) reads the document and names what is wrong with it.

Numbers are read exactly, by Eisel and Lemire's algorithm. A significand of at
most 19 digits is a 64-bit integer, and its product with a 128-bit truncated
power of five always decides the correctly rounded double (Mushtak and Lemire,
"Fast number parsing without fallback", 2023). This is how fast_float and
orjson's own parser read numbers.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from numpy.typing import NDArray

njit: Any
try:
    from numba import njit
except ImportError:  # pragma: no cover - exercised where numba is missing
    njit = None

AVAILABLE = njit is not None

#: What :func:`scan` answers for a document that is not of the usual shape.
NOT_MINE = 1
#: Document kinds: a list of records, a scene_gt.json mapping, a {"poses": [...]} body.
LIST, SCENE, BODY = 0, 1, 2
#: Value kinds of a record's keys.
V_INT, V_STRING, V_TRUE, V_FALSE, V_NULL, V_ROTATION, V_TRANSLATION = 0, 1, 2, 3, 4, 5, 6
#: Numbers per record: the rotation's 9, then the translation's 3.
NUMBERS = 12
#: Keys a record may have here; more, and the general path reads it.
MAX_KEYS = 32

#: The decimal exponents of the powers of five tabulated: beyond them a significand of at most 19
#: digits makes 0 or infinity, which the general path reads (as it does subnormal numbers).
_SMALLEST_Q, _LARGEST_Q = -342, 308


def _powers_of_five() -> NDArray[np.uint64]:
    """``(651, 2)`` the 128-bit truncated powers of five 5^q, q in [-342, 308], normalised so the
    top bit is set (for q < 0, the reciprocal rounded up), as fast_float tabulates them."""
    out = np.zeros((_LARGEST_Q - _SMALLEST_Q + 1, 2), dtype=np.uint64)
    for q in range(_SMALLEST_Q, _LARGEST_Q + 1):
        if q < 0:
            power5 = 5 ** -q
            z = power5.bit_length() if power5 & (power5 - 1) else power5.bit_length() - 1
            b = z + 127 if q >= -27 else 2 * z + 128
            c = (1 << b) // power5 + 1
            while c >= 1 << 128:
                c >>= 1
        else:
            c = 5 ** q
            while c < 1 << 127:
                c <<= 1
            while c >= 1 << 128:
                c >>= 1
        out[q - _SMALLEST_Q] = (c >> 64, c & ((1 << 64) - 1))
    return out


POWERS_OF_FIVE = _powers_of_five()

if njit is not None:
    _M32 = np.uint64(0xFFFFFFFF)
    _U32 = np.uint64(32)

    @njit(cache=True)
    def _mul128(a, b):  # pragma: no cover - compiled
        """The 128-bit product of two uint64, as (high, low)."""
        a_lo, a_hi = a & _M32, a >> _U32
        b_lo, b_hi = b & _M32, b >> _U32
        p0, p1, p2, p3 = a_lo * b_lo, a_lo * b_hi, a_hi * b_lo, a_hi * b_hi
        middle = (p0 >> _U32) + (p1 & _M32) + (p2 & _M32)
        low = (p0 & _M32) | (middle << _U32)
        high = p3 + (p1 >> _U32) + (p2 >> _U32) + (middle >> _U32)
        return high, low

    @njit(cache=True)
    def _clz(w):  # pragma: no cover - compiled
        """Leading zero bits of ``w`` (not 0), by halves: six steps, not one per bit."""
        n = 0
        for bits in (32, 16, 8, 4, 2, 1):
            if w >> np.uint64(64 - bits) == 0:
                w = w << np.uint64(bits)
                n += bits
        return n

    @njit(cache=True)
    def _double_bits(w, q, negative):  # pragma: no cover - compiled
        """The IEEE bits of ``w · 10^q`` correctly rounded (``w`` < 10^19), or 0 with ok False where
        the value would be subnormal, zero or infinite (the general path reads those)."""
        sign = np.uint64(1) << np.uint64(63) if negative else np.uint64(0)
        if w == 0:
            return sign, True
        if q < _SMALLEST_Q or q > _LARGEST_Q:
            return np.uint64(0), False
        lz = _clz(w)
        w = w << np.uint64(lz)
        index = q - _SMALLEST_Q
        high, low = _mul128(w, POWERS_OF_FIVE[index, 0])
        mask = np.uint64(0x1FF)  # 64 - 52 - 3 bits below the 55 that decide the rounding
        if high & mask == mask:
            high2, _ = _mul128(w, POWERS_OF_FIVE[index, 1])
            low = low + high2
            if high2 > low:
                high = high + np.uint64(1)
        upper = int(high >> np.uint64(63))
        shift = np.uint64(upper + 9)
        mantissa = high >> shift
        power2 = (((152170 + 65536) * q) >> 16) + 63 + upper - lz + 1023
        if power2 <= 0:
            return np.uint64(0), False
        if low <= np.uint64(1) and -4 <= q <= 23 and mantissa & np.uint64(3) == np.uint64(1):
            if (mantissa << shift) == high:
                mantissa = mantissa & ~np.uint64(1)  # halfway, to even: do not round up
        mantissa = mantissa + (mantissa & np.uint64(1))
        mantissa = mantissa >> np.uint64(1)
        if mantissa >= np.uint64(1) << np.uint64(53):
            mantissa = np.uint64(1) << np.uint64(52)
            power2 += 1
        mantissa = mantissa & ~(np.uint64(1) << np.uint64(52))
        if power2 >= 0x7FF:
            return np.uint64(0), False
        return sign | mantissa | (np.uint64(power2) << np.uint64(52)), True

    @njit(cache=True)
    def _space(buf, i):  # pragma: no cover - compiled
        n = buf.shape[0]
        while i < n and (buf[i] == 32 or buf[i] == 10 or buf[i] == 13 or buf[i] == 9):
            i += 1
        return i

    @njit(cache=True)
    def _string(buf, i):  # pragma: no cover - compiled
        """The end (after the closing quote) of a plain ASCII string starting at ``i``; -1 if not one."""
        n = buf.shape[0]
        if i >= n or buf[i] != 34:
            return -1
        i += 1
        while i < n:
            c = buf[i]
            if c == 34:
                return i + 1
            if c < 32 or c >= 128 or c == 92:  # control, non-ASCII, escape: the general path's
                return -1
            i += 1
        return -1

    @njit(cache=True)
    def _digit(w, digits, zeros, d):  # pragma: no cover - compiled
        """``w`` after one more decimal digit ``d``; ``ok`` False past 19 significant digits."""
        if d == 0:
            return w, digits, zeros + (1 if digits > 0 else 0), True
        if digits + zeros >= 19:
            return w, digits, zeros, False
        for _ in range(zeros):
            w = w * np.uint64(10)
        return w * np.uint64(10) + np.uint64(d), digits + zeros + 1, 0, True

    @njit(cache=True)
    def _exponent(buf, i):  # pragma: no cover - compiled
        """``(end, power)`` of a number's exponent after its ``e``, at ``i``; ``end`` -1 where no
        digit follows the sign. A power past 100000 stops growing: any number is out of range then."""
        n = buf.shape[0]
        negative = i < n and buf[i] == 45
        if i < n and (buf[i] == 43 or negative):
            i += 1
        if i >= n or buf[i] < 48 or buf[i] > 57:
            return -1, 0
        e = 0
        while i < n and 48 <= buf[i] <= 57:
            if e < 100000:
                e = e * 10 + (buf[i] - 48)
            i += 1
        return i, -e if negative else e

    @njit(cache=True)
    def _number(buf, i):  # pragma: no cover - compiled
        """``(end, bits, is_integer, integer, ok)`` of the JSON number at ``i``.

        Every digit goes into one 64-bit significand, as fast_float reads: exact while there are
        at most 19 digits (a pose's number has 16 or 17), and Eisel–Lemire rounds ``w · 10^q``
        correctly whatever trailing zeros ``w`` holds. Anything else (more digits, no number,
        a leading zero, a bare point) is read again, digit by digit, by :func:`_number_held`."""
        n = buf.shape[0]
        start = i
        negative = i < n and buf[i] == 45
        if negative:
            i += 1
        if i >= n or buf[i] < 48 or buf[i] > 57:
            return _number_held(buf, start)
        w, digits, q = np.uint64(0), 0, 0
        if buf[i] == 48:
            i += 1
        else:
            while i < n and 48 <= buf[i] <= 57:
                w = w * np.uint64(10) + np.uint64(buf[i] - 48)
                digits += 1
                i += 1
        integer = True
        if i < n and buf[i] == 46:
            integer = False
            i += 1
            fraction = i
            while i < n and 48 <= buf[i] <= 57:
                w = w * np.uint64(10) + np.uint64(buf[i] - 48)
                i += 1
            q, digits = fraction - i, digits + i - fraction
            if q == 0:
                return _number_held(buf, start)
        if digits > 19 or (i < n and 48 <= buf[i] <= 57):
            return _number_held(buf, start)
        if i < n and (buf[i] == 101 or buf[i] == 69):
            integer = False
            i, e = _exponent(buf, i + 1)
            if i < 0:
                return _number_held(buf, start)
            q += e
        if integer:
            if w > np.uint64(1) << np.uint64(53) or (negative and w == 0):
                return _number_held(buf, start)
            bits, ok = _double_bits(w, 0, negative)
            return i, bits, True, -np.int64(w) if negative else np.int64(w), ok
        if i - start > 400:
            return _number_held(buf, start)
        bits, ok = _double_bits(w, q, negative)
        if not ok:
            return _number_held(buf, start)  # its exponent may be in range once zeros are held back
        return i, bits, False, 0, ok

    @njit(cache=True)
    def _number_held(buf, i):  # pragma: no cover - compiled
        """:func:`_number`, digit by digit, trailing zeros held back until a digit follows (any
        number JSON allows; ``ok`` False where the general path must read it)."""
        n = buf.shape[0]
        start = i
        negative = i < n and buf[i] == 45
        if negative:
            i += 1
        if i >= n or buf[i] < 48 or buf[i] > 57:
            return i, np.uint64(0), False, 0, False
        # w holds the significant digits but for trailing zeros, which wait in ``zeros`` until a
        # digit other than 0 follows (or end as a power of ten): "1009603849340146368.0" is 19
        # digits and "1.500" is 15e-1.
        w, digits, zeros, q = np.uint64(0), 0, 0, 0
        if buf[i] == 48:
            i += 1
            if i < n and 48 <= buf[i] <= 57:  # a leading zero: not JSON
                return i, np.uint64(0), False, 0, False
        else:
            while i < n and 48 <= buf[i] <= 57:
                w, digits, zeros, ok = _digit(w, digits, zeros, buf[i] - 48)
                if not ok:
                    return i, np.uint64(0), False, 0, False
                i += 1
        integer = True
        if i < n and buf[i] == 46:
            integer = False
            i += 1
            if i >= n or buf[i] < 48 or buf[i] > 57:
                return i, np.uint64(0), False, 0, False
            while i < n and 48 <= buf[i] <= 57:
                w, digits, zeros, ok = _digit(w, digits, zeros, buf[i] - 48)
                if not ok:
                    return i, np.uint64(0), False, 0, False
                q -= 1
                i += 1
        q += zeros
        if i < n and (buf[i] == 101 or buf[i] == 69):
            integer = False
            end, e = _exponent(buf, i + 1)
            if end < 0:
                return i + 1, np.uint64(0), False, 0, False
            i, q = end, q + e
        if integer:
            # A whole number: a Python int to the general path. Only those a double holds
            # exactly are taken, and not "-0" (an int 0 there, a -0.0 here).
            limit = np.uint64(1) << np.uint64(53)
            for _ in range(q):  # its trailing zeros
                if w > limit:
                    break
                w = w * np.uint64(10)
            if w > limit or (negative and w == 0):
                return i, np.uint64(0), False, 0, False
            value = -np.int64(w) if negative else np.int64(w)
            bits, ok = _double_bits(w, 0, negative)
            return i, bits, True, value, ok
        if i - start > 400:
            return i, np.uint64(0), False, 0, False
        bits, ok = _double_bits(w, q, negative)
        return i, bits, False, 0, ok

    _ROTATION = np.frombuffer(b"cam_R_m2c", dtype=np.uint8)
    _TRANSLATION = np.frombuffer(b"cam_t_m2c", dtype=np.uint8)
    _OBJ_ID = np.frombuffer(b"obj_id", dtype=np.uint8)
    _SYM_INDEX = np.frombuffer(b"sym_index", dtype=np.uint8)
    _SYM_ANGLE = np.frombuffer(b"sym_angle_deg", dtype=np.uint8)
    _POSES = np.frombuffer(b"poses", dtype=np.uint8)
    _TRUE = np.frombuffer(b"true", dtype=np.uint8)
    _FALSE = np.frombuffer(b"false", dtype=np.uint8)
    _NULL = np.frombuffer(b"null", dtype=np.uint8)

    @njit(cache=True)
    def _same(buf, s, e, word):  # pragma: no cover - compiled
        """Whether ``buf[s:e]`` is ``word``."""
        if e - s != word.shape[0]:
            return False
        for k in range(word.shape[0]):
            if buf[s + k] != word[k]:
                return False
        return True

    @njit(cache=True)
    def _spans_equal(buf, s1, e1, s2, e2):  # pragma: no cover - compiled
        if e1 - s1 != e2 - s2:
            return False
        for k in range(e1 - s1):
            if buf[s1 + k] != buf[s2 + k]:
                return False
        return True

    @njit(cache=True)
    def _numbers(buf, i, r, first, count, bits, tok_s, tok_e, tok_int):  # pragma: no cover - compiled
        """``[`` ``count`` numbers ``]`` at ``i`` into row ``r`` from column ``first``; the end, or -1."""
        n = buf.shape[0]
        if i >= n or buf[i] != 91:
            return -1
        i = _space(buf, i + 1)
        for k in range(count):
            if k > 0:
                if i >= n or buf[i] != 44:
                    return -1
                i = _space(buf, i + 1)
            start = i
            end, value, is_int, _, ok = _number(buf, i)
            if not ok:
                return -1
            bits[r, first + k], tok_s[r, first + k], tok_e[r, first + k] = value, start, end
            tok_int[r, first + k] = is_int
            i = _space(buf, end)
        if i >= n or buf[i] != 93:
            return -1
        return i + 1

    @njit(cache=True)
    def _other(buf, i):  # pragma: no cover - compiled
        """``(end, kind)`` of a value beside the poses: a whole number, a plain string or a literal."""
        n = buf.shape[0]
        if i >= n:
            return -1, 0
        c = buf[i]
        if c == 34:
            return _string(buf, i), V_STRING
        if _same(buf, i, min(n, i + 4), _TRUE):
            return i + 4, V_TRUE
        if _same(buf, i, min(n, i + 5), _FALSE):
            return i + 5, V_FALSE
        if _same(buf, i, min(n, i + 4), _NULL):
            return i + 4, V_NULL
        if c == 45 or 48 <= c <= 57:
            end, _, is_int, _, ok = _number(buf, i)
            if ok and is_int:
                return end, V_INT
        return -1, 0

    @njit(cache=True)
    def _after(buf, i, close):  # pragma: no cover - compiled
        """After a member at ``i``: ``(next member, False)`` past a comma, ``(end, True)`` past the
        ``close`` byte, ``(-1, True)`` for anything else."""
        n = buf.shape[0]
        i = _space(buf, i)
        if i < n and buf[i] == 44:
            return _space(buf, i + 1), False
        if i < n and buf[i] == close:
            return i + 1, True
        return -1, True

    @njit(cache=True)
    def _record(buf, i, r, out):  # pragma: no cover - compiled
        """The record at ``i`` (a ``{``) as row ``r``; its end, or -1 if it is not of the usual shape."""
        n = buf.shape[0]
        meta, keys, bits, tok_s, tok_e, tok_int, obj = out
        first = meta[3]
        i = _space(buf, i + 1)
        seen_rotation, seen_translation = False, False
        obj[r, 0], obj[r, 1] = 0, 0
        while True:
            nk = meta[3]
            if nk - first >= MAX_KEYS or nk >= keys.shape[0]:
                return -1
            ks = i
            ke = _string(buf, i)
            if ke < 0:
                return -1
            i = _space(buf, ke)
            if i >= n or buf[i] != 58:
                return -1
            i = _space(buf, i + 1)
            vs = i
            if _same(buf, ks + 1, ke - 1, _ROTATION):
                i, kind, seen_rotation = _numbers(buf, i, r, 0, 9, bits, tok_s, tok_e, tok_int), V_ROTATION, True
            elif _same(buf, ks + 1, ke - 1, _TRANSLATION):
                i, kind, seen_translation = _numbers(buf, i, r, 9, 3, bits, tok_s, tok_e, tok_int), \
                    V_TRANSLATION, True
            elif _same(buf, ks + 1, ke - 1, _SYM_INDEX) or _same(buf, ks + 1, ke - 1, _SYM_ANGLE):
                return -1  # canonical labels already: the general path replaces them in place
            elif _same(buf, ks + 1, ke - 1, _OBJ_ID):
                end, _, is_int, value, ok = _number(buf, i)
                if not (ok and is_int):
                    return -1
                i, kind = end, V_INT
                obj[r, 0], obj[r, 1] = value, 1
            else:
                i, kind = _other(buf, i)
            if i < 0:
                return -1
            keys[nk, 0], keys[nk, 1], keys[nk, 2], keys[nk, 3], keys[nk, 4] = ks, ke, vs, i, kind
            for k in range(first, nk):  # a key twice: the general path keeps the last value
                if _spans_equal(buf, keys[k, 0], keys[k, 1], ks, ke):
                    return -1
            meta[3] = nk + 1
            i, closed = _after(buf, i, 125)
            if closed:
                return i if seen_rotation and seen_translation else -1

    @njit(cache=True)
    def _records(buf, i, out):  # pragma: no cover - compiled
        """A list of records at ``i`` (a ``[``); its end, or -1."""
        n = buf.shape[0]
        meta, bits, obj = out[0], out[2], out[6]
        if i >= n or buf[i] != 91:
            return -1
        i = _space(buf, i + 1)
        if i < n and buf[i] == 93:
            return i + 1
        while True:
            r = meta[2]
            if r >= bits.shape[0] or i >= n or buf[i] != 123:
                return -1
            obj[r, 2] = meta[3]
            i = _record(buf, i, r, out)
            if i < 0:
                return -1
            meta[2] = r + 1
            i, closed = _after(buf, i, 93)
            if closed:
                return i

    @njit(cache=True)
    def scan(buf, meta, groups, keys, bits, tok_s, tok_e, tok_int, obj):  # pragma: no cover - compiled
        """Read the document ``buf`` (uint8) into the arrays; 0, or :data:`NOT_MINE`.

        ``meta``: [status, kind, records, keys, groups]; ``groups`` (G, 3): each image's key span
        and its first record; ``keys`` (K, 5): each key's span, its value's span and kind;
        ``bits`` (R, 12) the numbers' IEEE bits, ``tok_s``/``tok_e`` their spans, ``tok_int``
        whether each was written as a whole number; ``obj`` (R, 3): obj_id, whether the record
        names one, and its first key.
        """
        n = buf.shape[0]
        out = (meta, keys, bits, tok_s, tok_e, tok_int, obj)
        meta[0], meta[2], meta[3], meta[4] = NOT_MINE, 0, 0, 0
        i = _space(buf, 0)
        if i < n and buf[i] == 91:
            meta[1] = LIST
            groups[0, 0], groups[0, 1], groups[0, 2] = 0, 0, 0
            meta[4] = 1
            i = _records(buf, i, out)
        elif i < n and buf[i] == 123:
            meta[1] = SCENE
            i = _space(buf, i + 1)
            if i < n and buf[i] == 125:
                i += 1
            else:
                while True:
                    g = meta[4]
                    if g >= groups.shape[0]:
                        return NOT_MINE
                    ks = i
                    ke = _string(buf, i)
                    if ke < 0:
                        return NOT_MINE
                    if _same(buf, ks + 1, ke - 1, _POSES):
                        if g > 0:
                            return NOT_MINE  # "poses" beside image ids: the general path's to refuse
                        meta[1] = BODY
                    elif meta[1] == BODY:
                        return NOT_MINE  # a body's other members (reference): the general path's
                    i = _space(buf, ke)
                    if i >= n or buf[i] != 58:
                        return NOT_MINE
                    i = _space(buf, i + 1)
                    groups[g, 0], groups[g, 1], groups[g, 2] = ks, ke, meta[2]
                    meta[4] = g + 1
                    i = _records(buf, i, out)
                    if i < 0:
                        return NOT_MINE
                    i, closed = _after(buf, i, 125)
                    if closed:
                        break
        else:
            return NOT_MINE
        if i < 0 or _space(buf, i) != n:
            return NOT_MINE
        meta[0] = 0
        return 0

    _SYM_INDEX_KEY = np.frombuffer(b'"sym_index"', dtype=np.uint8)
    _SYM_ANGLE_KEY = np.frombuffer(b'"sym_angle_deg"', dtype=np.uint8)

    @njit(cache=True)
    def _put(out, pos, byte):  # pragma: no cover - compiled
        out[pos] = byte
        return pos + 1

    @njit(cache=True)
    def _copy(out, pos, src, s, e):  # pragma: no cover - compiled
        out[pos:pos + e - s] = src[s:e]
        return pos + e - s

    @njit(cache=True)
    def _line(out, pos, pretty, depth):  # pragma: no cover - compiled
        """orjson's OPT_INDENT_2: a new line and two spaces per level; nothing when compact."""
        if not pretty:
            return pos
        pos = _put(out, pos, 10)
        for _ in range(2 * depth):
            pos = _put(out, pos, 32)
        return pos

    @njit(cache=True)
    def _colon(out, pos, pretty):  # pragma: no cover - compiled
        pos = _put(out, pos, 58)
        return _put(out, pos, 32) if pretty else pos

    @njit(cache=True)
    def _pose_numbers(out, pos, pretty, depth, src, text, r, first, count, w):  # pragma: no cover
        """A pose array of row ``r``: each number from ``text`` (its span in ``w.spans``) or, where
        ``w.original`` says so, as the input wrote it."""
        spans, original, tok_s, tok_e = w
        pos = _put(out, pos, 91)
        for k in range(count):
            if k > 0:
                pos = _put(out, pos, 44)
            pos = _line(out, pos, pretty, depth + 1)
            j = first + k
            if original[r, j]:
                pos = _copy(out, pos, src, tok_s[r, j], tok_e[r, j])
            else:
                pos = _copy(out, pos, text, spans[r * NUMBERS + j, 0], spans[r * NUMBERS + j, 1])
        pos = _line(out, pos, pretty, depth)
        return _put(out, pos, 93)

    @njit(cache=True)
    def _sym_member(out, pos, pretty, depth, key, sym_text, sym_spans, j):  # pragma: no cover
        pos = _put(out, pos, 44)
        pos = _line(out, pos, pretty, depth)
        pos = _copy(out, pos, key, 0, key.shape[0])
        pos = _colon(out, pos, pretty)
        return _copy(out, pos, sym_text, sym_spans[j, 0], sym_spans[j, 1])

    @njit(cache=True)
    def _emit_record(out, pos, pretty, depth, src, doc, r, w, sym):  # pragma: no cover - compiled
        keys, obj, records, nkeys = doc
        text = w[4]
        k0 = obj[r, 2]
        k1 = obj[r + 1, 2] if r + 1 < records else nkeys
        pos = _put(out, pos, 123)
        for k in range(k0, k1):
            if k > k0:
                pos = _put(out, pos, 44)
            pos = _line(out, pos, pretty, depth + 1)
            pos = _copy(out, pos, src, keys[k, 0], keys[k, 1])
            pos = _colon(out, pos, pretty)
            if keys[k, 4] == V_ROTATION:
                pos = _pose_numbers(out, pos, pretty, depth + 1, src, text, r, 0, 9, w[:4])
            elif keys[k, 4] == V_TRANSLATION:
                pos = _pose_numbers(out, pos, pretty, depth + 1, src, text, r, 9, 3, w[:4])
            else:
                pos = _copy(out, pos, src, keys[k, 2], keys[k, 3])
        with_sym, converted, sym_text, sym_spans = sym
        if with_sym and converted[r]:
            pos = _sym_member(out, pos, pretty, depth + 1, _SYM_INDEX_KEY, sym_text, sym_spans, 2 * r)
            pos = _sym_member(out, pos, pretty, depth + 1, _SYM_ANGLE_KEY, sym_text, sym_spans, 2 * r + 1)
        pos = _line(out, pos, pretty, depth)
        return _put(out, pos, 125)

    @njit(cache=True)
    def _emit_list(out, pos, pretty, depth, src, doc, r0, r1, w, sym):  # pragma: no cover
        if r0 == r1:
            pos = _put(out, pos, 91)
            return _put(out, pos, 93)
        pos = _put(out, pos, 91)
        for r in range(r0, r1):
            if r > r0:
                pos = _put(out, pos, 44)
            pos = _line(out, pos, pretty, depth + 1)
            pos = _emit_record(out, pos, pretty, depth + 1, src, doc, r, w, sym)
        pos = _line(out, pos, pretty, depth)
        return _put(out, pos, 93)

    @njit(cache=True)
    def emit(out, pretty, src, meta, groups, keys, obj, spans, original, tok_s, tok_e, text,
             with_sym, converted, sym_text, sym_spans):  # pragma: no cover - compiled
        """Write the scanned document with its numbers from ``text`` into ``out`` (large enough):
        its length. ``spans`` (R·12, 2) locate each number in ``text``; ``original`` (R, 12)
        keeps a number as the input wrote it; ``with_sym``: converted records gain
        ``sym_index`` and ``sym_angle_deg`` (their texts at ``sym_spans`` 2r and 2r+1)."""
        kind, records, nkeys, ngroups = meta[1], meta[2], meta[3], meta[4]
        doc = (keys, obj, records, nkeys)
        w = (spans, original, tok_s, tok_e, text)
        sym = (with_sym, converted, sym_text, sym_spans)
        pos = 0
        if kind == LIST:
            return _emit_list(out, pos, pretty, 0, src, doc, 0, records, w, sym)
        pos = _put(out, pos, 123)
        if ngroups == 0:
            return _put(out, pos, 125)
        for g in range(ngroups):
            if g > 0:
                pos = _put(out, pos, 44)
            pos = _line(out, pos, pretty, 1)
            pos = _copy(out, pos, src, groups[g, 0], groups[g, 1])
            pos = _colon(out, pos, pretty)
            r1 = groups[g + 1, 2] if g + 1 < ngroups else records
            pos = _emit_list(out, pos, pretty, 1, src, doc, groups[g, 2], r1, w, sym)
        pos = _line(out, pos, pretty, 0)
        return _put(out, pos, 125)

    @njit(cache=True)
    def split_numbers(text, spans):  # pragma: no cover - compiled
        """The spans of the numbers of orjson's ``[a,b,...]`` (no spaces); their count."""
        n = text.shape[0]
        count, start = 0, 1
        for i in range(1, n):
            c = text[i]
            if c == 44 or c == 93:
                if i > start:
                    spans[count, 0], spans[count, 1] = start, i
                    count += 1
                start = i + 1
        return count
