"""`cuecast serve`: the set-top decoder daemon (see docs/serve.md).

Modules: ``config`` (settings, config file), ``inputs`` (UDP / HTTP / file readers),
``cues`` (live reassembly, programme clock, the cuer from the P layer or resynthesized from K), ``engine`` (the live loop),
``outputs`` (MPEG-TS over UDP, HLS, RGBA overlay, JSON-lines events), ``status``
(/health, /metrics, JSON logs), ``daemon`` (signals, reload).
"""
