"""French text normalisation: what espeak-ng reads wrong, written out in words.

input: one clean line of subtitle text (markup already removed);
output: the same text with numbers, times, ordinals, centuries, decimals,
        percentages, currencies, abbreviations, units and symbols spelled out
        as a French speaker says them, plus a list of flags
        ``{"word": original, "reason": ..., "as": spoken}`` for each
        expansion (the front end reports them; a reviewer can check them).

The cases come from ``shared/notes/espeak-fr.md`` (``3e étage`` read
``tʁwa ə``, ``XXe`` spelled out, ``15 €`` read ``əʁo``, ``14 h 05`` read
``aʃ``...). Punctuation that ends a breath group is kept; dots and commas
inside numbers and abbreviations are consumed here, so the breath-group
splitter downstream never sees them.
"""

from __future__ import annotations

import re
from typing import Callable

# --------------------------------------------------------------------------
# cardinal and ordinal numbers

_UNITS = ["zéro", "un", "deux", "trois", "quatre", "cinq", "six", "sept", "huit", "neuf",
          "dix", "onze", "douze", "treize", "quatorze", "quinze", "seize"]
_TENS = {2: "vingt", 3: "trente", 4: "quarante", 5: "cinquante", 6: "soixante"}

#: numbers above this are read digit group by digit group (phone numbers, codes)
MAX_CARDINAL = 999_999_999_999


def _below_100(n: int) -> str:
    if n <= 16:
        return _UNITS[n]
    if n < 20:
        return "dix-" + _UNITS[n - 10]
    t, u = divmod(n, 10)
    if t in (7, 9):  # soixante-dix, quatre-vingt-dix: 60/80 + (10..19)
        base = "soixante" if t == 7 else "quatre-vingt"
        rest = n - (60 if t == 7 else 80)
        if rest == 11 and t == 7:
            return "soixante et onze"
        return f"{base}-{_below_100(rest)}"
    if t == 8:
        return "quatre-vingts" if u == 0 else f"quatre-vingt-{_UNITS[u]}"
    if u == 0:
        return _TENS[t]
    if u == 1:
        return f"{_TENS[t]} et un"
    return f"{_TENS[t]}-{_UNITS[u]}"


def _below_1000(n: int) -> str:
    h, r = divmod(n, 100)
    if h == 0:
        return _below_100(r)
    head = "cent" if h == 1 else f"{_UNITS[h]} cent"
    if r == 0:
        return head + ("s" if h > 1 else "")
    return f"{head} {_below_100(r)}"


def cardinal(n: int, feminine: bool = False) -> str:
    """French words for an integer: ``cardinal(81) == "quatre-vingt-un"``.

    ``feminine`` gives *une* for a final *un* (``vingt et une heures``).
    """
    if n < 0:
        return "moins " + cardinal(-n, feminine)
    if n > MAX_CARDINAL:
        return " ".join(_UNITS[int(d)] for d in str(n))
    parts: list[str] = []
    for value, sing, plur in ((10**9, "un milliard", "milliards"), (10**6, "un million", "millions")):
        q, n = divmod(n, value)
        if q:
            parts.append(sing if q == 1 else f"{cardinal(q)} {plur}")
    q, n = divmod(n, 1000)
    if q:
        # "quatre-vingt mille", "deux cent mille": no plural s before mille
        head = _below_1000(q)
        if head.endswith(("vingts", "cents")):
            head = head[:-1]
        parts.append("mille" if q == 1 else f"{head} mille")
    if n or not parts:
        parts.append(_below_1000(n))
    out = " ".join(parts)
    # "deux cents millions", "quatre-vingts millions" keep their s; before "mille" they lost it above
    if feminine and (out == "un" or out.endswith((" un", "-un"))):
        out = out[:-2] + "une"
    return out


def ordinal(n: int, feminine: bool = False) -> str:
    """French ordinal: 1 -> premier/première, 2 -> deuxième, 21 -> vingt et unième."""
    if n == 1:
        return "première" if feminine else "premier"
    w = cardinal(n)
    if w.endswith("cinq"):
        return w + "uième"
    if w.endswith("neuf"):
        return w[:-1] + "vième"
    if w.endswith(("vingts", "cents")):
        w = w[:-1]
    if w.endswith("e"):
        w = w[:-1]
    return w + "ième"


def decimal(int_part: str, frac: str) -> str:
    """``3,05`` -> "trois virgule zéro cinq" (leading zeros of the fraction said one by one)."""
    zeros = len(frac) - len(frac.lstrip("0"))
    rest = frac.lstrip("0")
    words = [cardinal(int(int_part)), "virgule"] + ["zéro"] * zeros
    if rest:
        words.append(cardinal(int(rest)))
    return " ".join(words)


# --------------------------------------------------------------------------
# roman numerals

_ROMAN = {"I": 1, "V": 5, "X": 10, "L": 50, "C": 100, "D": 500, "M": 1000}
_ROMAN_RE = r"(?:M{0,3})(?:CM|CD|D?C{0,3})(?:XC|XL|L?X{0,3})(?:IX|IV|V?I{0,3})"


def roman(s: str) -> int:
    total, prev = 0, 0
    for ch in reversed(s):
        v = _ROMAN[ch]
        total = total - v if v < prev else total + v
        prev = max(prev, v)
    return total


#: names after which a roman numeral is a regnal number (Louis XIV, Jean-Paul II)
REGNAL_NAMES = {"louis", "henri", "charles", "françois", "napoléon", "philippe", "jean",
                "jean-paul", "benoît", "pie", "léon", "paul", "élisabeth", "elizabeth",
                "édouard", "guillaume", "george", "georges", "richard", "jacques", "alexandre",
                "nicolas", "pierre", "frédéric", "victor-emmanuel", "grégoire", "innocent",
                "clément", "urbain", "sixte", "boniface", "jules", "juan", "carlos", "felipe"}

# --------------------------------------------------------------------------
# abbreviations, units, currencies, symbols (tables as data)

#: abbreviations read in full (matched as whole tokens, case-sensitive)
ABBREVIATIONS = {
    "M.": "monsieur", "MM.": "messieurs", "Mr": "monsieur", "Mr.": "monsieur",
    "Mme": "madame", "Mme.": "madame", "Mmes": "mesdames", "Mlle": "mademoiselle",
    "Mlles": "mesdemoiselles", "Dr": "docteur", "Dr.": "docteur", "Pr": "professeur",
    "Pr.": "professeur", "Me": "maître", "St": "saint", "Ste": "sainte",
    "etc.": "et-cetera", "etc": "et-cetera", "cf.": "confer", "c.-à-d.": "c'est-à-dire",
    "p.ex.": "par exemple", "env.": "environ", "av.": "avant", "apr.": "après",
    "J.-C.": "Jésus-Christ", "n°": "numéro", "N°": "numéro", "bd": "boulevard",
    "Cie": "compagnie", "Gén.": "général", "Mgr": "monseigneur", "vs": "contre",
    "vs.": "contre", "OK": "okay", "ok": "okay", "tél.": "téléphone", "Tél.": "téléphone",
}
#: abbreviations that need a capitalized name after them (Me Dupont, not "me")
_NEEDS_NAME = {"M.", "MM.", "Me", "Dr", "Pr", "St", "Ste", "Mgr", "Gén."}

#: units after a number: (singular, plural)
UNITS = {
    "km/h": ("kilomètre heure", "kilomètres heure"), "km": ("kilomètre", "kilomètres"),
    "m": ("mètre", "mètres"), "cm": ("centimètre", "centimètres"), "mm": ("millimètre", "millimètres"),
    "kg": ("kilo", "kilos"), "g": ("gramme", "grammes"), "mg": ("milligramme", "milligrammes"),
    "t": ("tonne", "tonnes"), "l": ("litre", "litres"), "L": ("litre", "litres"),
    "cl": ("centilitre", "centilitres"), "ml": ("millilitre", "millilitres"),
    "ha": ("hectare", "hectares"), "km²": ("kilomètre carré", "kilomètres carrés"),
    "m²": ("mètre carré", "mètres carrés"), "m2": ("mètre carré", "mètres carrés"),
    "°C": ("degré", "degrés"), "°": ("degré", "degrés"),
    "min": ("minute", "minutes"), "mn": ("minute", "minutes"), "s": ("seconde", "secondes"),
    "ans": ("an", "ans"), "Mo": ("mégaoctet", "mégaoctets"), "Go": ("gigaoctet", "gigaoctets"),
    "ko": ("kilooctet", "kilooctets"), "kW": ("kilowatt", "kilowatts"), "W": ("watt", "watts"),
    "V": ("volt", "volts"), "Hz": ("hertz", "hertz"), "kHz": ("kilohertz", "kilohertz"),
    "M": ("million", "millions"), "Md": ("milliard", "milliards"), "Mds": ("milliard", "milliards"),
}
#: currencies: symbol -> (singular, plural, name of the cents or "")
CURRENCIES = {
    "€": ("euro", "euros", "centimes"), "EUR": ("euro", "euros", "centimes"),
    "$": ("dollar", "dollars", "cents"), "USD": ("dollar", "dollars", "cents"),
    "£": ("livre", "livres", "pence"), "¥": ("yen", "yens", ""),
    "CHF": ("franc suisse", "francs suisses", "centimes"), "FCFA": ("franc CFA", "francs CFA", ""),
}
#: symbols read as words wherever they stand
SYMBOLS = {"&": "et", "@": "arobase", "+": "plus", "=": "égale", "×": "fois", "÷": "divisé par",
           "½": "un demi", "¼": "un quart", "¾": "trois quarts", "§": "paragraphe",
           "‰": "pour mille", "%": "pour cent", "~": "environ", "≈": "environ", "#": "dièse",
           "°": "degrés", "€": "euros", "$": "dollars", "£": "livres", "/": " ", "*": " ",
           "_": " ", "\\": " ", "|": " ", "^": " ", "<": " ", ">": " ", "«": " ", "»": " ",
           "“": " ", "”": " ", "\"": " ", "(": " ", ")": " ", "[": " ", "]": " ", "{": " ", "}": " "}

MONTHS = ["janvier", "février", "mars", "avril", "mai", "juin", "juillet", "août", "septembre",
          "octobre", "novembre", "décembre"]

_SP = r"[ \u00a0\u202f\u2009]"          # spaces that may sit inside numbers and before units
_NUM = r"\d{1,3}(?:" + _SP + r"\d{3})+|\d+"   # 1 500 000 or 1500


_KEEP_GLUED = re.compile(r"\d+(?:ers|res|ères|er|re|ère|ere|e|ème|eme|è|nd|nde|es|èmes|h\d*|"
                         + "|".join(re.escape(u) for u in sorted(UNITS, key=len, reverse=True) if u[0].isalpha())
                         + r")")


#: fractions said as words (the others are read as their two numbers)
FRACTIONS = {(1, 2): "un demi", (1, 3): "un tiers", (2, 3): "deux tiers", (1, 4): "un quart",
             (3, 4): "trois quarts"}


def _int(s: str) -> int:
    return int(re.sub(_SP, "", s))


class Normalizer:
    """``Normalizer().normalize(text) -> (text, flags)``.

    Rules run in a fixed order, most specific first (times before numbers,
    currencies before decimals); each rewrites its matches into words.
    """

    _compiled: list | None = None

    def __init__(self) -> None:
        self.flags: list[dict] = []
        if Normalizer._compiled is None:
            Normalizer._compiled = self._compile()
        self._rules = [(rx, getattr(self, name), reason) for rx, name, reason in Normalizer._compiled]

    def _compile(self) -> list:
        cur = "|".join(re.escape(c) for c in sorted(CURRENCIES, key=len, reverse=True))
        unit = "|".join(re.escape(u) for u in sorted(UNITS, key=len, reverse=True))
        rules: list[tuple[re.Pattern, Callable[[re.Match], str], str]] = [
            # 21h30, 14 h 05, 8h, 0 h 15 — before any other number rule
            (re.compile(r"(?<![\d,.])(\d{1,2})" + _SP + r"?h" + _SP + r"?(\d{2})?(?![\wà-ÿ])"), self._time, "expanded-number"),
            # 12h30 written 12:30 only when followed by a time word is ambiguous: left to espeak
            # centuries and ordinals in roman numerals: XXe siècle, IIIe République, Ier
            (re.compile(r"\b(" + _ROMAN_RE + r")(e|ème|eme|è|er|re|ère|ᵉ|ᵉʳ)(?![\wà-ÿ])"), self._roman_ordinal, "expanded-number"),
            # regnal numbers: Louis XIV, Jean-Paul II
            (re.compile(r"\b([A-ZÀ-Ý][\wà-ÿ-]+)" + _SP + r"(" + _ROMAN_RE + r")\b"), self._regnal, "expanded-number"),
            # arabic ordinals: 1er, 1re, 1ère, 2e, 3ème, 2nd, 2nde, 4ᵉ
            (re.compile(r"(?<![\d,.])(\d+)(ers|res|ères|er|re|ère|ere|e|ème|eme|è|nd|nde|ᵉ|ᵉʳ|ʳᵉ|es|èmes)(?![\wà-ÿ])"), self._ordinal, "expanded-number"),
            # currencies before the amount: $3.50, € 12
            (re.compile(r"(" + cur + r")" + _SP + r"?(" + _NUM + r")(?:[,.](\d{1,2}))?(?!\d)" + r"(?:" + _SP + r"?(M|Md|Mds)\b)?"), self._currency_before, "expanded-number"),
            # amounts: 12 €, 3,50 $, 1 500 €, 12 M€, 3 millions d'euros is already words
            (re.compile(r"(?<![\d,.])(" + _NUM + r")(?:[,.](\d{1,2}))?" + _SP + r"?(M|Md|Mds)?" + _SP + r"?(" + cur + r")(?![A-Za-z])"), self._currency_after, "expanded-number"),
            # percentages: 50 %, 3,5%, 12 pour cent is already words
            (re.compile(r"(?<![\d,.])(" + _NUM + r")(?:[,.](\d+))?" + _SP + r"?(%|‰)"), self._percent, "expanded-number"),
            # numbers with units: 50 km/h, 3,5 kg, -5 °C, 200 m²
            (re.compile(r"(?<![\d,.\wà-ÿ])(-|\+)?(" + _NUM + r")(?:[,.](\d+))?" + _SP + r"?(" + unit + r")(?![\wà-ÿ²])"), self._unit, "expanded-number"),
            # the fractions said as such: 1/2 -> un demi, 3/4 -> trois quarts (24/7, 3/1 are left as they are)
            (re.compile(r"(?<![\d/,.])([1-3])/([2-4])(?![\d/])"), self._fraction, "expanded-number"),
            # ranges and scores: 10-12 -> dix à douze
            (re.compile(r"(?<![\d,.\wà-ÿ-])(\d+)" + _SP + r"?[-–]" + _SP + r"?(\d+)(?![\d,.])"), self._range, "expanded-number"),
            # decimals: 3,5 ; 0,05 ; 3.5 (a dot followed by exactly three digits is a thousands separator)
            (re.compile(r"(?<![\d,.])(-|\+)?(\d+),(\d+)(?![\d,])"), self._decimal, "expanded-number"),
            (re.compile(r"(?<![\d,.])(-|\+)?(\d+)\.(\d{1,2}|\d{4,})(?![\d.])"), self._decimal, "expanded-number"),
            (re.compile(r"(?<![\d,.])(\d{1,3}(?:\.\d{3})+)(?![\d.])"), self._dotted_int, "expanded-number"),
            # plain integers (with spaces as thousands separators), negative signs
            (re.compile(r"(?<![\d\wà-ÿ])(-|−)?(" + _NUM + r")(?![\d])"), self._integer, "expanded-number"),
        ]
        return [(rx, fn.__name__, reason) for rx, fn, reason in rules]

    # -- public ------------------------------------------------------------
    def normalize(self, text: str) -> tuple[str, list[dict]]:
        self.flags = []
        t = text.replace("\u2019", "'").replace("\u02bc", "'").replace("`", "'")
        t = re.sub(r"\.\.\.+", "…", t)
        # dotted acronyms: S.N.C.F. -> SNCF (their dots are not pauses)
        t = re.sub(r"\b((?:[A-Z]\.){2,})", lambda m: m.group(1).replace(".", "") + " ", t)
        t = self._dates(t)
        t = self._abbreviations(t)
        # digits glued to letters: A380 -> A 380, 3D -> 3 D, covid-19 -> covid 19
        # (ordinals like 3e, units like 5km and times like 8h are matched first)
        t = self._split_digits_in_words(t)
        for rx, fn, reason in self._rules:
            t = rx.sub(lambda m, fn=fn, reason=reason: self._apply(m, fn, reason), t)
        t = self._symbols(t)
        t = re.sub(r"[ \t\u00a0\u202f\u2009]+", " ", t).strip()
        t = re.sub(r" ([.,…])", r"\1", t)
        return t, self.flags

    # -- helpers -----------------------------------------------------------
    def _apply(self, m: re.Match, fn, reason: str) -> str:
        spoken = fn(m)
        if spoken == m.group(0):
            return spoken
        return self._flag(m.group(0), spoken, reason)

    def _flag(self, original: str, spoken: str, reason: str) -> str:
        self.flags.append({"word": original.strip(), "reason": reason, "as": spoken.strip()})
        # keep a space on each side so the words never glue to neighbours
        lead = " " if original[:1].isspace() else ""
        return f"{lead}{spoken} "

    def _abbreviations(self, t: str) -> str:
        def sub(m: re.Match) -> str:
            tok = m.group(1)
            full = ABBREVIATIONS.get(tok)
            if full is None:
                return m.group(0)
            after = t[m.end():]
            if tok in _NEEDS_NAME and not re.match(r"[ \u00a0]+[A-ZÀ-Ý]", after):
                return m.group(0)
            self.flags.append({"word": tok, "reason": "abbreviation", "as": full})
            return m.group(0).replace(tok, full)
        return re.sub(r"(?<![\wà-ÿ.])(n°|N°|(?:[A-Za-zÀ-ÿ]+\.?)(?:-?[A-Za-zÀ-ÿ]+\.)*)(?![\wà-ÿ])", sub, t)

    def _dates(self, t: str) -> str:
        """12/05/2024 -> douze mai deux mille vingt-quatre (day first, as in France; a year is
        needed: 24/7 and 3/1 are not dates)."""
        def sub(m: re.Match) -> str:
            d, mo, y = int(m.group(1)), int(m.group(2)), m.group(3)
            if not (1 <= d <= 31 and 1 <= mo <= 12):
                return m.group(0)
            year = int(y) + (2000 if len(y) == 2 else 0)
            out = f"{'premier' if d == 1 else cardinal(d)} {MONTHS[mo - 1]} {cardinal(year)}"
            self.flags.append({"word": m.group(0), "reason": "expanded-number", "as": out})
            return out
        return re.sub(r"(?<![\d/])(\d{1,2})/(\d{1,2})/(\d{4}|\d{2})(?![\d/])", sub, t)

    def _split_digits_in_words(self, t: str) -> str:
        if not any(ch.isdigit() for ch in t):
            return t

        def sub(m: re.Match) -> str:
            word = m.group(0)
            # ordinals, times, roman-free units and amounts are left to the rules
            if _KEEP_GLUED.fullmatch(word):
                return word
            parts = re.findall(r"\d+|[^\d]+", word)
            out = " ".join(p.strip("-") for p in parts if p.strip("-"))
            self.flags.append({"word": word, "reason": "digits-in-word", "as": out})
            return out
        return re.sub(r"(?<![\w-])(?=[\w-]*\d)(?=[\w-]*[A-Za-zÀ-ÿ])[\wÀ-ÿ]+(?:-[\wÀ-ÿ]+)*", sub, t)

    def _symbols(self, t: str) -> str:
        out = []
        for ch in t:
            w = SYMBOLS.get(ch)
            if w is None:
                out.append(ch)
            else:
                if w.strip():
                    self.flags.append({"word": ch, "reason": "symbol", "as": w})
                out.append(f" {w} ")
        return "".join(out)

    # -- rules -------------------------------------------------------------
    def _time(self, m: re.Match) -> str:
        h = int(m.group(1))
        mm = m.group(2)
        if h > 24 or (mm is not None and int(mm) > 59):
            return m.group(0)
        hw = cardinal(h, feminine=True)
        s = f"{hw} heure" + ("s" if h > 1 else "")
        if mm is not None and int(mm) > 0:
            s += " " + cardinal(int(mm), feminine=True)
        return s

    def _roman_ordinal(self, m: re.Match) -> str:
        r, suf = m.group(1), m.group(2)
        # one letter is a numeral only for I, V, X ("Le", "Ce", "De" are words)
        if not r or (len(r) == 1 and r not in "IVX"):
            return m.group(0)
        n = roman(r)
        fem = suf in ("re", "ère")
        return ordinal(n, fem)

    def _regnal(self, m: re.Match) -> str:
        name, r = m.group(1), m.group(2)
        if not r or name.lower() not in REGNAL_NAMES:
            return m.group(0)
        n = roman(r)
        return f"{name} " + ("premier" if n == 1 else cardinal(n))

    def _ordinal(self, m: re.Match) -> str:
        n, suf = int(m.group(1)), m.group(2)
        plural = suf in ("es", "èmes", "ers", "res", "ères")
        if suf in ("nd", "nde"):
            return "second" if suf == "nd" else "seconde"
        w = ordinal(n, feminine=suf in ("re", "ère", "ere", "ʳᵉ", "res", "ères"))
        return w + ("s" if plural else "")

    def _money(self, amount: str, cents: str | None, scale: str | None, cur: str) -> str:
        sing, plur, cent_name = CURRENCIES[cur]
        n = _int(amount)
        if scale:
            big = {"M": "million", "Md": "milliard", "Mds": "milliard"}[scale]
            if cents:
                num = decimal(str(n), cents)
                return f"{num} {big}s de {plur}" if plur[0] not in "aeiouéè" else f"{num} {big}s d'{plur}"
            big = big if n == 1 else big + "s"
            de = "d'" if plur[0] in "aeiouéè" else "de "
            return f"{cardinal(n)} {big} {de}{plur}"
        s = f"{cardinal(n, feminine=sing.startswith('livre'))} {sing if n == 1 else plur}"
        if n >= 10**6 and n % 10**6 == 0 and not cents:
            # a round number of millions takes "de": dix millions d'euros, deux milliards de dollars
            s = f"{cardinal(n)} {'d' + chr(39) if plur[0] in 'aeiouéè' else 'de '}{plur}"
        if cents and int(cents):
            c = int(cents.ljust(2, "0"))
            s += f" {cardinal(c)}"
        return s

    def _fraction(self, m: re.Match) -> str:
        return FRACTIONS.get((int(m.group(1)), int(m.group(2))), m.group(0))

    def _currency_before(self, m: re.Match) -> str:
        return self._money(m.group(2), m.group(3), m.group(4), m.group(1))

    def _currency_after(self, m: re.Match) -> str:
        return self._money(m.group(1), m.group(2), m.group(3), m.group(4))

    def _percent(self, m: re.Match) -> str:
        num = decimal(str(_int(m.group(1))), m.group(2)) if m.group(2) else cardinal(_int(m.group(1)))
        return f"{num} pour {'cent' if m.group(3) == '%' else 'mille'}"

    def _unit(self, m: re.Match) -> str:
        sign, num, frac, unit = m.group(1), m.group(2), m.group(3), m.group(4)
        n = _int(num)
        sing, plur = UNITS[unit]
        words = decimal(str(n), frac) if frac else cardinal(n, feminine=sing in ("seconde", "minute", "tonne"))
        if sign == "-":
            words = "moins " + words
        elif sign == "+":
            words = "plus " + words
        many = frac is not None or n > 1
        if unit in ("M", "Md", "Mds"):
            return f"{words} {plur if many else sing}"
        return f"{words} {plur if many else sing}"

    def _range(self, m: re.Match) -> str:
        return f"{cardinal(int(m.group(1)))} à {cardinal(int(m.group(2)))}"

    def _decimal(self, m: re.Match) -> str:
        sign = {"-": "moins ", "+": "plus "}.get(m.group(1) or "", "")
        return sign + decimal(m.group(2), m.group(3))

    def _dotted_int(self, m: re.Match) -> str:
        return cardinal(int(m.group(1).replace(".", "")))

    def _integer(self, m: re.Match) -> str:
        digits = re.sub(_SP, "", m.group(2))
        zeros = len(digits) - len(digits.lstrip("0"))
        if zeros and len(digits) > 1:  # 01 23 45 (a phone number), 007: the zeros are said
            rest = digits.lstrip("0")
            return " ".join(["zéro"] * zeros + ([cardinal(int(rest))] if rest else []))
        s = cardinal(_int(m.group(2)))
        return ("moins " + s) if m.group(1) else s


def normalize(text: str) -> tuple[str, list[dict]]:
    """Spell out numbers, symbols and abbreviations: ``("21h30", ...) -> "vingt et une heures trente"``."""
    return Normalizer().normalize(text)
