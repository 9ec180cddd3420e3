"""Custom Mitsuba plugins for spectral phenomena Mitsuba 3 lacks.

* ``dispersive_dielectric`` (:mod:`.dispersive`): smooth glass whose index
  follows Cauchy's law n(λ) = A + B/λ². A refraction can follow only one
  wavelength, so it marks itself *hero-only* and needs
* ``hero_path`` (:mod:`.hero_path`): a unidirectional path tracer with MIS,
  like the stock ``path``, that collapses a path to its hero wavelength
  (lane 0) once, on its first hero-only refraction.
* ``thin_film`` (:mod:`.thin_film`): a thin dielectric film (soap bubble, or a
  film on a dark substrate) with Airy interference reflectance per wavelength.

* ``delta_aux`` (:mod:`.delta_aux`, RGB variants): the aux features (albedo, normal,
  depth) of the first non-delta surface, seen through glass and mirrors.

Registration is per Mitsuba variant and must happen after the variant is set
and before ``mi.load_dict``; :func:`register` (the spectral plugins) and
:func:`register_aux` (``delta_aux``) do it once per variant. The BSDFs are
spectral-only: scenes substitute built-in BSDFs in RGB (aux) mode.
"""

from __future__ import annotations

SPECTRAL_VARIANTS = ("llvm_ad_spectral", "scalar_spectral")
RGB_VARIANTS = ("llvm_ad_rgb", "scalar_rgb")
# (group, variant) pairs already registered: each group once per variant.
_registered: set[tuple[str, str]] = set()


def _register_once(group: str, variants: tuple[str, ...], register_group) -> None:
    import mitsuba as mi

    from specdenoise.errors import SpecdenoiseError

    variant = mi.variant()
    if (group, variant) in _registered:
        return
    if variant not in variants:
        raise SpecdenoiseError(
            f"specdenoise {group} needs a variant in {variants}, not {variant!r}"
        )
    register_group(mi)
    _registered.add((group, variant))


def register() -> None:
    """Register the spectral plugins in the active (spectral) Mitsuba variant; idempotent."""

    def spectral(mi) -> None:
        from specdenoise.plugins import dispersive, hero_path, thin_film

        mi.register_bsdf(
            "dispersive_dielectric", lambda props: dispersive.DispersiveDielectric(props)
        )
        mi.register_bsdf("thin_film", lambda props: thin_film.ThinFilm(props))
        mi.register_integrator("hero_path", lambda props: hero_path.HeroPathIntegrator(props))

    _register_once("plugins", SPECTRAL_VARIANTS, spectral)


def register_aux() -> None:
    """Register ``delta_aux`` in the active (RGB) Mitsuba variant; idempotent."""

    def aux(mi) -> None:
        from specdenoise.plugins import delta_aux

        mi.register_integrator("delta_aux", lambda props: delta_aux.DeltaAuxIntegrator(props))

    _register_once("aux integrator", RGB_VARIANTS, aux)
