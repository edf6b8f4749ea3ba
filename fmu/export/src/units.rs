//! SI units in Modelica notation ("N.m", "m/s2", "kg.m2", "rad/s") to FMI 2.0 BaseUnit exponents.

pub use fmu_types::{BaseUnit, BASE_UNIT_NAMES};

fn symbol(sym: &str) -> Option<([i32; 8], f64)> {
    // kg m s A K mol cd rad
    Some(match sym {
        "kg" => ([1, 0, 0, 0, 0, 0, 0, 0], 1.0),
        "g" => ([1, 0, 0, 0, 0, 0, 0, 0], 1e-3),
        "m" => ([0, 1, 0, 0, 0, 0, 0, 0], 1.0),
        "mm" => ([0, 1, 0, 0, 0, 0, 0, 0], 1e-3),
        "cm" => ([0, 1, 0, 0, 0, 0, 0, 0], 1e-2),
        "s" => ([0, 0, 1, 0, 0, 0, 0, 0], 1.0),
        "ms" => ([0, 0, 1, 0, 0, 0, 0, 0], 1e-3),
        "A" => ([0, 0, 0, 1, 0, 0, 0, 0], 1.0),
        "K" => ([0, 0, 0, 0, 1, 0, 0, 0], 1.0),
        "mol" => ([0, 0, 0, 0, 0, 1, 0, 0], 1.0),
        "cd" => ([0, 0, 0, 0, 0, 0, 1, 0], 1.0),
        "rad" => ([0, 0, 0, 0, 0, 0, 0, 1], 1.0),
        "deg" => ([0, 0, 0, 0, 0, 0, 0, 1], std::f64::consts::PI / 180.0),
        "N" => ([1, 1, -2, 0, 0, 0, 0, 0], 1.0),
        "Pa" => ([1, -1, -2, 0, 0, 0, 0, 0], 1.0),
        "kPa" => ([1, -1, -2, 0, 0, 0, 0, 0], 1e3),
        "MPa" => ([1, -1, -2, 0, 0, 0, 0, 0], 1e6),
        "bar" => ([1, -1, -2, 0, 0, 0, 0, 0], 1e5),
        "J" => ([1, 2, -2, 0, 0, 0, 0, 0], 1.0),
        "W" => ([1, 2, -3, 0, 0, 0, 0, 0], 1.0),
        "Hz" => ([0, 0, -1, 0, 0, 0, 0, 0], 1.0),
        "1" => ([0; 8], 1.0),
        _ => return None,
    })
}

/// Parses a unit such as "N.m", "m/s2", "N.s/m", "kg.m2", "1/s".
pub fn parse(unit: &str) -> Result<BaseUnit, String> {
    let mut result = BaseUnit::default();
    let mut parts = unit.split('/');
    let numerator = parts.next().unwrap_or("");
    let denominators: Vec<&str> = parts.collect();
    let mut apply = |group: &str, sign: i32| -> Result<(), String> {
        for factor in group.split('.') {
            let split = factor
                .find(|c: char| c.is_ascii_digit() || c == '-')
                .filter(|&i| i > 0)
                .unwrap_or(factor.len());
            let (sym, exp) = factor.split_at(split);
            let exponent: i32 = if exp.is_empty() {
                1
            } else {
                exp.parse()
                    .map_err(|_| format!("unit '{unit}': bad exponent in '{factor}'"))?
            };
            let (e, f) =
                symbol(sym).ok_or_else(|| format!("unit '{unit}': unknown symbol '{sym}'"))?;
            for (r, e) in result.exponents.iter_mut().zip(e) {
                *r += sign * exponent * e;
            }
            result.factor *= f.powi(sign * exponent);
        }
        Ok(())
    };
    apply(numerator, 1)?;
    for d in denominators {
        apply(d, -1)?;
    }
    Ok(result)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parses_compound_units() {
        assert_eq!(parse("N.m").unwrap().exponents, [1, 2, -2, 0, 0, 0, 0, 0]);
        assert_eq!(parse("m/s2").unwrap().exponents, [0, 1, -2, 0, 0, 0, 0, 0]);
        assert_eq!(parse("N.s/m").unwrap().exponents, [1, 0, -1, 0, 0, 0, 0, 0]);
        assert_eq!(parse("kg.m2").unwrap().exponents, [1, 2, 0, 0, 0, 0, 0, 0]);
        assert_eq!(parse("rad/s").unwrap().exponents, [0, 0, -1, 0, 0, 0, 0, 1]);
        assert_eq!(parse("1/s").unwrap().exponents, [0, 0, -1, 0, 0, 0, 0, 0]);
        assert_eq!(parse("1").unwrap().exponents, [0; 8]);
        assert!((parse("MPa").unwrap().factor - 1e6).abs() < 1e-6);
        assert!(parse("furlong").is_err());
        assert!(parse("m^2").is_err());
    }
}
