//! The validity period of the coordinator's TLS certificate, read before it serves: a certificate
//! that has expired or is not valid yet would make every worker's handshake fail with a message
//! only the worker sees, so the coordinator refuses to start on one and names the file and the
//! dates. Only the leaf certificate's `notBefore` / `notAfter` are read (a small DER walk over
//! the fields in front of them); everything else is left to rustls.

use std::time::{SystemTime, UNIX_EPOCH};

/// A certificate's validity period, in seconds since the Unix epoch (UTC).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Validity {
    /// `notBefore`.
    pub not_before: i64,
    /// `notAfter`.
    pub not_after: i64,
}

/// Why a certificate's dates could not be read, or do not include now.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum DatesError {
    /// The DER does not hold the fields of an X.509 certificate where they belong.
    #[error("not an X.509 certificate: {0}")]
    Malformed(&'static str),
    /// `notAfter` is in the past.
    #[error("expired on {} (valid from {} to {}; now {})", date(.validity.not_after), date(.validity.not_before), date(.validity.not_after), date(*.now))]
    Expired {
        /// The certificate's dates.
        validity: Validity,
        /// The time it was checked at.
        now: i64,
    },
    /// `notBefore` is in the future.
    #[error("not valid before {} (valid from {} to {}; now {}): check the clocks", date(.validity.not_before), date(.validity.not_before), date(.validity.not_after), date(*.now))]
    NotYetValid {
        /// The certificate's dates.
        validity: Validity,
        /// The time it was checked at.
        now: i64,
    },
}

/// The validity period of the DER certificate `der`.
pub fn validity(der: &[u8]) -> Result<Validity, DatesError> {
    let bad = DatesError::Malformed;
    let (cert, _) = element(der, SEQUENCE).ok_or(bad("no outer SEQUENCE"))?;
    let (tbs, _) = element(cert, SEQUENCE).ok_or(bad("no tbsCertificate"))?;
    let mut rest = tbs;
    // [0] version, optional.
    if rest.first() == Some(&0xa0) {
        rest = element(rest, 0xa0).ok_or(bad("bad version"))?.1;
    }
    for (tag, what) in [
        (INTEGER, "no serial number"),
        (SEQUENCE, "no signature algorithm"),
        (SEQUENCE, "no issuer"),
    ] {
        rest = element(rest, tag).ok_or(bad(what))?.1;
    }
    let (dates, _) = element(rest, SEQUENCE).ok_or(bad("no validity"))?;
    let (not_before, dates) = time(dates).ok_or(bad("bad notBefore"))?;
    let (not_after, _) = time(dates).ok_or(bad("bad notAfter"))?;
    Ok(Validity {
        not_before,
        not_after,
    })
}

/// Whether `der` is valid at `now` (seconds since the epoch).
pub fn check_at(der: &[u8], now: i64) -> Result<Validity, DatesError> {
    let v = validity(der)?;
    if now > v.not_after {
        Err(DatesError::Expired { validity: v, now })
    } else if now < v.not_before {
        Err(DatesError::NotYetValid { validity: v, now })
    } else {
        Ok(v)
    }
}

/// Whether `der` is valid now.
pub fn check_now(der: &[u8]) -> Result<Validity, DatesError> {
    let now = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| i64::try_from(d.as_secs()).unwrap_or(i64::MAX));
    check_at(der, now)
}

const INTEGER: u8 = 0x02;
const SEQUENCE: u8 = 0x30;
const UTC_TIME: u8 = 0x17;
const GENERALIZED_TIME: u8 = 0x18;

/// The content of the DER element of `tag` at the start of `input`, and what follows it.
fn element(input: &[u8], tag: u8) -> Option<(&[u8], &[u8])> {
    let (&first, rest) = input.split_first()?;
    if first != tag {
        return None;
    }
    let (&len0, rest) = rest.split_first()?;
    let (len, rest) = if len0 < 0x80 {
        (usize::from(len0), rest)
    } else {
        let n = usize::from(len0 & 0x7f);
        if n == 0 || n > 4 || rest.len() < n {
            return None;
        }
        let len = rest[..n]
            .iter()
            .fold(0usize, |acc, &b| (acc << 8) | usize::from(b));
        (len, &rest[n..])
    };
    (rest.len() >= len).then(|| rest.split_at(len))
}

/// A UTCTime or GeneralizedTime at the start of `input` (`YYMMDDHHMMSSZ` or
/// `YYYYMMDDHHMMSSZ`), as seconds since the epoch, and what follows it.
fn time(input: &[u8]) -> Option<(i64, &[u8])> {
    let (text, rest, year) = match *input.first()? {
        UTC_TIME => {
            let (text, rest) = element(input, UTC_TIME)?;
            let yy = digits(text.get(..2)?)?;
            // RFC 5280: 50..99 are 19xx, 00..49 are 20xx.
            let year = if yy >= 50 { 1900 + yy } else { 2000 + yy };
            (text.get(2..)?, rest, year)
        }
        GENERALIZED_TIME => {
            let (text, rest) = element(input, GENERALIZED_TIME)?;
            (text.get(4..)?, rest, digits(text.get(..4)?)?)
        }
        _ => return None,
    };
    if text.len() != 11 || text[10] != b'Z' {
        return None;
    }
    let field = |i: usize| digits(&text[i..i + 2]);
    let (month, day) = (field(0)?, field(2)?);
    let (hour, minute, second) = (field(4)?, field(6)?, field(8)?);
    if !(1..=12).contains(&month) || !(1..=31).contains(&day) || hour > 23 || minute > 59 {
        return None;
    }
    let days = days_from_civil(year, month, day);
    Some((days * 86_400 + hour * 3600 + minute * 60 + second, rest))
}

fn digits(text: &[u8]) -> Option<i64> {
    text.iter().try_fold(0i64, |acc, &b| {
        if b.is_ascii_digit() {
            Some(acc * 10 + i64::from(b - b'0'))
        } else {
            None
        }
    })
}

/// Days from 1970-01-01 to the proleptic Gregorian date (Howard Hinnant's algorithm).
fn days_from_civil(year: i64, month: i64, day: i64) -> i64 {
    let y = if month <= 2 { year - 1 } else { year };
    let era = y.div_euclid(400);
    let yoe = y - era * 400;
    let mp = (month + 9) % 12;
    let doy = (153 * mp + 2) / 5 + day - 1;
    let doe = yoe * 365 + yoe / 4 - yoe / 100 + doy;
    era * 146_097 + doe - 719_468
}

/// `YYYY-MM-DD HH:MM:SS UTC` of seconds since the epoch.
pub fn date(secs: i64) -> String {
    let days = secs.div_euclid(86_400);
    let rem = secs.rem_euclid(86_400);
    // Inverse of `days_from_civil`.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02} {:02}:{:02}:{:02} UTC",
        rem / 3600,
        rem % 3600 / 60,
        rem % 60
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use rustls_pki_types::CertificateDer;
    use rustls_pki_types::pem::PemObject;

    fn leaf(pem: &[u8]) -> Vec<u8> {
        CertificateDer::pem_slice_iter(pem)
            .next()
            .unwrap()
            .unwrap()
            .to_vec()
    }

    #[test]
    fn dates_round_trip_through_the_calendar() {
        assert_eq!(days_from_civil(1970, 1, 1), 0);
        assert_eq!(date(0), "1970-01-01 00:00:00 UTC");
        assert_eq!(date(951_782_400), "2000-02-29 00:00:00 UTC");
        assert_eq!(date(4_102_444_799), "2099-12-31 23:59:59 UTC");
    }

    #[test]
    fn the_test_certificates_dates_are_read_and_checked() {
        let ws = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/data/tls");
        let good = leaf(&std::fs::read(ws.join("cert.pem")).unwrap());
        let v = validity(&good).unwrap();
        // `openssl x509 -noout -dates`: Dec 13 19:28:13 2026 GMT to Nov 19 19:28:13 2126 GMT.
        assert_eq!(date(v.not_before), "2026-12-13 19:28:13 UTC");
        assert_eq!(date(v.not_after), "2126-11-19 19:28:13 UTC");
        assert!(check_at(&good, v.not_before + 1).is_ok());
        let early = check_at(&good, v.not_before - 1).unwrap_err();
        assert!(matches!(early, DatesError::NotYetValid { .. }), "{early}");
        let expired = leaf(&std::fs::read(ws.join("expired/cert.pem")).unwrap());
        let err = check_now(&expired).unwrap_err();
        assert!(
            err.to_string().starts_with("expired on 2021-01-01"),
            "{err}"
        );
        assert!(matches!(
            validity(&good[..40]),
            Err(DatesError::Malformed(_))
        ));
        assert!(validity(b"").is_err());
    }
}
