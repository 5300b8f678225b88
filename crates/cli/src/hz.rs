//! Frequencies in Hz given on the command line (`frf --from/--to`, `modes
//! --min-freq/--max-freq`, `tune --band`): one upper limit and one
//! refusal for all of them.

/// Highest frequency accepted (Hz). At `frf --to 1e300` ω² overflowed to
/// infinity and the first LDLᵀ of `K − ω²M + jωD` reported the model as
/// "numerically singular" (`modes --max-freq 1e300`: "zero pivot in
/// LDLᵀ"; `tune --band 0.1:1e300`: "the closed-loop receptance of every
/// design tried is not finite", blaming the absorber mass). ω² itself is
/// finite up to about 2·10¹⁵³ Hz, but `ω²·M`, the products of the
/// factorization and the squared norms of an error estimate overflow long
/// before, by the size of the mass entries, and well below overflow ω²M
/// swamps K (`modes --max-freq 1e20` on the small station: "the Sturm
/// count proves 42 eigenvalue(s) … but only 1 were found", a count of
/// `K − ω²M` that only sees M). 10¹⁵ Hz keeps ω² ≈ 4·10³¹: its square
/// (≈ 1.6·10⁶³) and its products with any mass or stiffness entry of a
/// physical model in any unit system leave more than 200 decades below
/// overflow; and it lies beyond every vibration a continuum structural
/// model describes (optical frequencies), so no meaningful request is
/// refused.
pub const MAX_HZ: f64 = 1e15;

/// Refuses a frequency `hz` above [`MAX_HZ`], naming the option `flag`
/// and quoting its value `shown` as the command line gave it
/// ([`crate::given::shown`]). NaN and infinity are left to the caller's
/// own check (a finite frequency is asked for there).
pub fn check_max(flag: &str, shown: &str, hz: f64) -> anyhow::Result<()> {
    if hz.is_finite() && hz > MAX_HZ {
        anyhow::bail!(
            "{flag} {shown}: frequencies up to {MAX_HZ:e} Hz are accepted; above that ω² \
             (ω = 2π·f) overflows double precision or ω²M swamps K in K − ω²M + jωD, and \
             the result is meaningless"
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::check_max;

    #[test]
    fn a_frequency_above_the_limit_is_refused_as_typed() {
        assert!(check_max("--to", "1e15", 1e15).is_ok());
        assert!(check_max("--to", "nan", f64::NAN).is_ok());
        let e = check_max("--to", "1e300", 1e300).unwrap_err().to_string();
        assert!(
            e.starts_with("--to 1e300: frequencies up to 1e15 Hz are accepted;"),
            "{e}"
        );
    }
}
