"""What every identification estimator shares: scikit-learn's estimator contract.

An estimator is built from its settings only (``ARMAX(na=4, nb=2, nc=2)``);
each constructor parameter is stored, as given, in the attribute of the same
name, so :meth:`Estimator.get_params` can read the settings back and
:func:`sklearn.base.clone` can build an unfitted copy.  ``fit(data)`` learns,
stores what it learned in attributes ending in ``_`` (``params_``,
``model_``, ...) and returns the estimator; using a fitted-only method before
that raises :class:`~forcekit._core.errors.NotFittedError`.  ``score(data)``
says how well the fitted model explains a data set, larger is better (each
estimator documents its measure).

scikit-learn is not needed: the contract is duck-typed (``get_params``,
``set_params``, and ``__sklearn_is_fitted__`` for the fitted check), so
:func:`sklearn.base.clone` works on these estimators where scikit-learn is
installed.  (They carry no scikit-learn tags, which its validation helpers
of version 1.6 on also ask for.)

References
----------
L. Buitinck et al., "API design for machine learning software: experiences
from the scikit-learn project", ECML PKDD Workshop, 2013 (the estimator
interface: ``__init__`` stores settings, ``fit`` returns self, learned
attributes end in ``_``).
scikit-learn developers, "Developing scikit-learn estimators", the
``get_params``/``set_params`` and ``clone`` rules.
"""

from __future__ import annotations

import inspect
from abc import ABC, abstractmethod
from typing import Any, ClassVar

from .._core.errors import NotFittedError, ParameterError

__all__ = ["Estimator", "NotFittedError"]


class Estimator(ABC):
    """Base of the identification estimators (scikit-learn's estimator contract).

    A subclass

    * takes its settings as explicit constructor parameters (no ``*args`` or
      ``**kwargs``) and stores each, as given, under its own name (it may
      validate them, but must not convert or copy them: :func:`sklearn.base.clone`
      checks that the stored value is the one passed);
    * implements :meth:`fit` (returning ``self``) and :meth:`score`;
    * names in :attr:`_fitted_attribute` the learned attribute whose presence
      means "fitted" (set once the fit has succeeded).

    Notes
    -----
    :meth:`set_params` checks the new settings with the constructor's own
    validation and, when a setting changes, discards the fit: learned
    attributes computed with other settings (orders, parameterisation, ...)
    would no longer match them.  (scikit-learn leaves that case undefined.)
    """

    #: The learned attribute that exists exactly when the estimator is fitted.
    _fitted_attribute: ClassVar[str] = "params_"

    # --- settings ---------------------------------------------------------------------
    @classmethod
    def _param_names(cls) -> tuple[str, ...]:
        """The constructor's parameter names, in signature order."""
        params = inspect.signature(cls.__init__).parameters.values()
        variadic = [p.name for p in params
                    if p.kind in (inspect.Parameter.VAR_POSITIONAL, inspect.Parameter.VAR_KEYWORD)]
        if variadic:
            raise TypeError(f"{cls.__name__}.__init__ takes *{variadic[0]}: an estimator's "
                            "settings must be explicit parameters")
        return tuple(p.name for p in params if p.name != "self")

    def get_params(self, deep: bool = True) -> dict[str, Any]:
        """The settings, ``{name: value}`` for every constructor parameter.

        Parameters
        ----------
        deep : bool
            Also list the settings of parameters that are estimators themselves,
            as ``"<parameter>__<setting>"`` (scikit-learn's nesting).

        Returns
        -------
        dict
        """
        out: dict[str, Any] = {}
        for name in self._param_names():
            value = getattr(self, name)
            if deep and hasattr(value, "get_params") and not isinstance(value, type):
                out.update((f"{name}__{k}", v) for k, v in value.get_params().items())
            out[name] = value
        return out

    def set_params(self, **params: Any) -> Estimator:
        """Change settings; returns ``self``.

        The new settings are validated as the constructor validates them, all
        together (so dependent settings may change at once).  When any value
        changes, the fit is discarded.

        Parameters
        ----------
        **params
            ``name=value`` for constructor parameters; ``"<parameter>__<setting>"``
            for a setting of a nested estimator.

        Returns
        -------
        self

        Raises
        ------
        ParameterError
            A name that is not a constructor parameter (the message lists the
            valid names), or a value the constructor refuses.
        """
        if not params:
            return self
        cls = type(self).__name__
        valid = self._param_names()
        own: dict[str, Any] = {}
        nested: dict[str, dict[str, Any]] = {}
        for key, value in params.items():
            name, nesting, sub = key.partition("__")
            if name not in valid:
                raise ParameterError(f"{cls}.set_params: {name!r} is not a parameter of {cls}: "
                                     f"expected one of {', '.join(valid)}")
            if nesting:
                if not hasattr(getattr(self, name), "set_params"):
                    raise ParameterError(f"{cls}.set_params: {key!r}: {cls}.{name} = "
                                         f"{getattr(self, name)!r} has no settings of its own")
                nested.setdefault(name, {})[sub] = value
            else:
                own[name] = value
        checked = type(self)(**{**self.get_params(deep=False), **own})   # the constructor's checks
        changed = any(getattr(self, n) is not v for n, v in own.items()) or bool(nested)
        for name in own:
            setattr(self, name, getattr(checked, name))
        for name, sub in nested.items():
            getattr(self, name).set_params(**sub)
        if changed:
            self._discard_fit()
        return self

    def _discard_fit(self) -> None:
        for name in [n for n in vars(self) if n.endswith("_") and not n.startswith("_")]:
            delattr(self, name)

    # --- the fit ------------------------------------------------------------------------
    @abstractmethod
    def fit(self, data: Any) -> Estimator:
        """Learn from ``data``; returns ``self``."""

    @abstractmethod
    def score(self, data: Any) -> float:
        """How well the fitted model explains ``data`` (larger is better)."""

    def __sklearn_is_fitted__(self) -> bool:
        """Whether :meth:`fit` has succeeded (scikit-learn's ``check_is_fitted`` asks this)."""
        return self._fitted_attribute in vars(self)

    def _check_fitted(self) -> None:
        """Raise :class:`NotFittedError` unless the estimator is fitted."""
        if not self.__sklearn_is_fitted__():
            raise NotFittedError(f"this {type(self).__name__} is not fitted yet: call "
                                 ".fit(data) before using the model")

    # --- display ------------------------------------------------------------------------
    def __repr__(self) -> str:
        """``Name(setting=value, ...)`` with the settings that differ from their defaults."""
        params = inspect.signature(type(self).__init__).parameters
        shown = [f"{name}={getattr(self, name)!r}" for name in self._param_names()
                 if _differs(getattr(self, name), params[name].default)]
        return f"{type(self).__name__}({', '.join(shown)})"


def _differs(value: Any, default: Any) -> bool:
    """Whether a setting is to be shown: no default, or a value unequal to it."""
    if default is inspect.Parameter.empty:
        return True
    if value is default:
        return False
    try:
        same = value == default
    except Exception:                     # arrays and other objects without a plain ==
        return True
    return not (isinstance(same, bool) and same)
