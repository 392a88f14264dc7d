"""The paper's own products, built on the general ones (``products``): the caption claims judged
by one rule (``claims``), the qualitative statements measured (``statements``), the
investigation of claims that do not reproduce as printed (``investigate``), the generated
reproduction report, docs/reproduction.md (``report``), and the reproduction of the paper's
figures from the shipped specs (``reproduce``)."""
