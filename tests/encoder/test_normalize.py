"""Normalisation: each kind of issue 2 and of shared/notes/espeak-fr.md, checked against French written by hand."""

import pytest

from encoder.normalize import cardinal, decimal, normalize, ordinal, roman


@pytest.mark.parametrize("n,words", [
    (0, "zéro"), (1, "un"), (16, "seize"), (17, "dix-sept"), (21, "vingt et un"),
    (22, "vingt-deux"), (70, "soixante-dix"), (71, "soixante et onze"), (77, "soixante-dix-sept"),
    (80, "quatre-vingts"), (81, "quatre-vingt-un"), (91, "quatre-vingt-onze"), (100, "cent"),
    (101, "cent un"), (180, "cent quatre-vingts"), (200, "deux cents"), (201, "deux cent un"),
    (1000, "mille"), (1998, "mille neuf cent quatre-vingt-dix-huit"), (2024, "deux mille vingt-quatre"),
    (80000, "quatre-vingt mille"), (200000, "deux cent mille"), (1_000_000, "un million"),
    (2_500_000, "deux millions cinq cent mille"), (3_000_000_000, "trois milliards"),
])
def test_cardinals_follow_french_spelling(n, words):
    assert cardinal(n) == words


def test_feminine_and_ordinals():
    assert cardinal(21, feminine=True) == "vingt et une"
    assert [ordinal(n) for n in (1, 2, 5, 9, 11, 21, 80, 100)] == [
        "premier", "deuxième", "cinquième", "neuvième", "onzième", "vingt et unième",
        "quatre-vingtième", "centième"]
    assert ordinal(1, feminine=True) == "première"
    assert decimal("3", "05") == "trois virgule zéro cinq"
    assert roman("XIV") == 14 and roman("MCMXCIX") == 1999


@pytest.mark.parametrize("text,spoken", [
    # times
    ("Il est 21h30.", "Il est vingt et une heures trente."),
    ("À 14 h 05, départ.", "À quatorze heures cinq, départ."),
    ("Rendez-vous à 8h", "Rendez-vous à huit heures"),
    ("à 1h", "à une heure"),
    ("12h15", "douze heures quinze"),
    # ordinals and centuries
    ("le 1er mai", "le premier mai"),
    ("la 1re fois", "la première fois"),
    ("au 3e étage", "au troisième étage"),
    ("le 2nd tour", "le second tour"),
    ("le XXe siècle", "le vingtième siècle"),
    ("la IIIe République", "la troisième République"),
    ("Louis XIV", "Louis quatorze"),
    ("François Ier", "François premier"),
    # decimals and percentages
    ("3,5 litres", "trois virgule cinq litres"),
    ("0,05", "zéro virgule zéro cinq"),
    ("une hausse de 12,5 %", "une hausse de douze virgule cinq pour cent"),
    ("50%", "cinquante pour cent"),
    # currencies
    ("12 €", "douze euros"),
    ("1 €", "un euro"),
    ("3,50 $", "trois dollars cinquante"),
    ("$3.50", "trois dollars cinquante"),
    ("1,89 €", "un euro quatre-vingt-neuf"),
    ("12 M€", "douze millions d'euros"),
    # thousands
    ("1 500 personnes", "mille cinq cents personnes"),
    ("1.500 euros", "mille cinq cents euros"),
    # abbreviations
    ("M. Dupont", "monsieur Dupont"),
    ("Mme Durand et Mlle Dubois", "madame Durand et mademoiselle Dubois"),
    ("le Dr Martin", "le docteur Martin"),
    ("n° 5", "numéro cinq"),
    ("etc.", "et-cetera"),
    # units and symbols
    ("-5 °C", "moins cinq degrés"),
    ("50 km/h", "cinquante kilomètres heure"),
    ("5 kg", "cinq kilos"),
    ("toi & moi", "toi et moi"),
    # dates, phone numbers, dotted acronyms, plural ordinals
    ("le 12/05/2024", "le douze mai deux mille vingt-quatre"),
    ("le 1/3/24", "le premier mars deux mille vingt-quatre"),
    ("24/7", "vingt-quatre sept"),
    ("Appelez le 01 23 45.", "Appelez le zéro un vingt-trois quarante-cinq."),
    ("la S.N.C.F. annonce", "la SNCF annonce"),
    ("les 1ers jours", "les premiers jours"),
    # digits in words, ranges
    ("A380", "A trois cent quatre-vingts"),
    ("TF1 et M6", "TF un et M six"),
    ("le covid-19", "le covid dix-neuf"),
    ("3-1", "trois à un"),
    # fractions said as such, and a round number of millions takes "de"
    ("1/2 litre", "un demi litre"),
    ("les 3/4 des gens", "les trois quarts des gens"),
    ("les 2/3 du pays", "les deux tiers du pays"),
    ("en 1/4 de finale", "en un quart de finale"),
    ("10 000 000 €", "dix millions d'euros"),
    ("2 000 000 000 $", "deux milliards de dollars"),
    ("1 200 000 €", "un million deux cent mille euros"),
])
def test_normalisation_writes_what_is_said(text, spoken):
    assert normalize(text)[0] == spoken


def test_words_that_look_like_numerals_are_left_alone():
    for text in ("Le chat", "De plus", "Ce matin", "Me voilà", "Il vit", "Mi-temps", "me Dupont"):
        assert normalize(text)[0] == text


def test_every_expansion_is_flagged_with_what_it_became():
    _, flags = normalize("M. Martin arrive à 21h30.")
    assert {"word": "M.", "reason": "abbreviation", "as": "monsieur"} in flags
    assert {"word": "21h30", "reason": "expanded-number", "as": "vingt et une heures trente"} in flags
