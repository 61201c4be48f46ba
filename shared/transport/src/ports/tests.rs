//! Unit tests of the ports: iceoryx2 errors told apart by their variants.

use super::open::{classify_event, classify_pubsub, Retry};
use super::services::CreateError;
use iceoryx2::service::builder::event::{EventCreateError, EventOpenError};
use iceoryx2::service::builder::publish_subscribe::{
    PublishSubscribeCreateError, PublishSubscribeOpenError,
};

#[test]
fn create_errors_are_told_apart_by_variant() {
    assert!(PublishSubscribeCreateError::AlreadyExists.already_exists());
    assert!(!PublishSubscribeCreateError::InsufficientPermissions.already_exists());
    assert!(EventCreateError::AlreadyExists.already_exists());
    assert!(!EventCreateError::IsBeingCreatedByAnotherInstance.already_exists());
}

#[test]
fn open_errors_of_another_layout_are_refused_the_rest_retried() {
    use EventOpenError as E;
    for e in [
        E::IncompatibleAttributes,
        E::IncompatibleMessagingPattern,
        E::IncompatibleNotifierDeadEvent,
    ] {
        assert!(matches!(classify_event(&e), Retry::Incompatible), "{e:?}");
    }
    for e in [
        E::DoesNotExist,
        E::IsMarkedForDestruction,
        E::HangsInCreation,
    ] {
        assert!(matches!(classify_event(&e), Retry::Again), "{e:?}");
    }
    use PublishSubscribeOpenError as P;
    assert!(matches!(
        classify_pubsub(&P::IncompatibleTypes),
        Retry::Incompatible
    ));
    assert!(matches!(classify_pubsub(&P::DoesNotExist), Retry::Again));
}
