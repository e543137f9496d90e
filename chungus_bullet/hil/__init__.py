"""Human in the loop (paper Sec. III-C): pixel selection, annotators, the terminal labelling
app, the crash-safe session store and the loop (`HilLearner`) that the `label` command and the
navigation episode runner share. Submodules import lazily; nothing here pulls in torch."""
