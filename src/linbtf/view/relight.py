def write_relight(*a, **k): raise NotImplementedError
