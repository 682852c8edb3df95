//! The server-side interceptor: checks `authorization: Bearer <token>` (when a token is
//! configured), then the request rate limit (when one is). Wrap every service but health with
//! it (see [`crate::server::ServerSecurity::guard`]).

use std::sync::Arc;

use tonic::{Request, Status};

use crate::rate::RateLimiter;
use crate::token::Token;

/// The metadata key the token travels in.
pub const AUTHORIZATION: &str = "authorization";

/// The interceptor; cheap to clone (the rate limiter is shared by all clones).
#[derive(Clone, Debug, Default)]
pub struct Guard {
    token: Option<Token>,
    rate: Option<Arc<RateLimiter>>,
}

impl Guard {
    /// A guard that asks for `token` (if any) and applies `rate` (if any).
    pub fn new(token: Option<Token>, rate: Option<Arc<RateLimiter>>) -> Self {
        Guard { token, rate }
    }

    fn authenticate(token: &Token, request: &Request<()>) -> Result<(), Status> {
        let Some(value) = request.metadata().get(AUTHORIZATION) else {
            return Err(Status::unauthenticated(
                "no authorization metadata: this server needs `authorization: Bearer <token>` \
                 (clients: --token-file PATH or FOUNDOBJ_TOKEN)",
            ));
        };
        let presented = value.as_bytes();
        let Some(secret) = presented
            .strip_prefix(b"Bearer ")
            .or_else(|| presented.strip_prefix(b"bearer "))
        else {
            return Err(Status::unauthenticated(
                "authorization metadata is not of the form `Bearer <token>`",
            ));
        };
        if token.matches(secret) {
            Ok(())
        } else {
            Err(Status::unauthenticated("invalid token"))
        }
    }
}

impl tonic::service::Interceptor for Guard {
    fn call(&mut self, request: Request<()>) -> Result<Request<()>, Status> {
        // Authentication first, so that unauthenticated callers cannot use up the rate that
        // legitimate ones get.
        if let Some(token) = &self.token {
            Guard::authenticate(token, &request)?;
        }
        if let Some(rate) = &self.rate
            && !rate.try_acquire()
        {
            return Err(Status::resource_exhausted(format!(
                "request rate limit of {} per second exceeded (--max-requests-per-s); retry later",
                rate.per_s()
            )));
        }
        Ok(request)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tonic::service::Interceptor;

    fn request(auth: Option<&str>) -> Request<()> {
        let mut r = Request::new(());
        if let Some(a) = auth {
            r.metadata_mut().insert(AUTHORIZATION, a.parse().unwrap());
        }
        r
    }

    #[test]
    fn token_checks() {
        let token = Token::parse("0123456789abcdef", "test").unwrap();
        let mut g = Guard::new(Some(token), None);
        let code = |r| g.clone().call(r).map(|_| ()).map_err(|s| s.code());
        assert_eq!(code(request(None)), Err(tonic::Code::Unauthenticated));
        assert_eq!(
            code(request(Some("Bearer 0123456789abcdeX"))),
            Err(tonic::Code::Unauthenticated)
        );
        assert_eq!(
            code(request(Some("0123456789abcdef"))),
            Err(tonic::Code::Unauthenticated)
        );
        assert_eq!(code(request(Some("Bearer 0123456789abcdef"))), Ok(()));
        assert!(g.call(request(Some("bearer 0123456789abcdef"))).is_ok());
    }

    #[test]
    fn no_token_lets_everything_through_the_rate_limit_refuses() {
        let mut g = Guard::new(None, Some(Arc::new(RateLimiter::new(1.0))));
        assert!(g.call(request(None)).is_ok());
        let refused = g.call(request(None)).unwrap_err();
        assert_eq!(refused.code(), tonic::Code::ResourceExhausted);
        assert!(refused.message().contains("--max-requests-per-s"));
    }
}
