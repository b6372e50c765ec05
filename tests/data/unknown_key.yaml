# `horizon` is not a scenario key (t_final is): loading must refuse it by name.
base: fixed
horizon: 10.0
